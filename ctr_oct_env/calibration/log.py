"""Calibration logs: what a bench records, read and written (formats in docs/calibration.md).

A log is a sequence of control iterations in the order they ran: the joints commanded to the
stages, the joints the stages report (if any), the tracked tip in the B-scan and whether the
tracker had lost it. Three CSV layouts are read (:func:`read_log` tells them apart by their
columns):

- the **bench log** (``FORMAT_NAME``, version ``FORMAT_VERSION``): what
  :func:`write_bench_log` writes; a ``#`` header naming the format, its version, the units and
  the pixel pitch, then one row per iteration;
- a **plain CSV**: joint columns (every joint of the robot's n tubes, ``alpha1_rad, rho1_m, …,
  alpha<n>_rad, rho<n>_m``, or the paper's two task joints ``alpha<n>_rad, rho_m``: the
  innermost rotation and the two innermost stages' translation) and the measured tip as
  ``x_um, y_um`` or ``x_px, y_px``, optionally ``lost``;
- the **bridge iteration log** of ``ctr-oct bridge run --log``: each row's tip was measured at
  the joints the *previous* row commanded, so its first row (the start pose is not in it) and
  rows without a previous command are dropped (the bridge drives the paper's three tubes).

The number of tubes (1 to 4) is the log's: the bench log's ``cmd_alpha<i>_rad`` columns and a
plain CSV's joint columns say it; a fit refuses a log of another robot than its prior's.

Image coordinates: x is the column, y the row (px, pixel centres at integers); µm are px × the
pixel pitch, measured from the centre of pixel (0, 0) (the tracker's convention,
docs/tracking.md).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctr_oct_env.joints import MAX_TUBES, paper_joint_set

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "JOINT_COLUMNS",
    "CalibrationLog",
    "LogError",
    "from_bridge_records",
    "joint_columns",
    "read_log",
    "task_columns",
    "write_bench_log",
]

FORMAT_NAME = "ctr-oct bench log"
FORMAT_VERSION = 1


def joint_columns(n_tubes: int) -> tuple[str, ...]:
    """[α1, ρ1, …, αn, ρn] (rad, m): the order of q (docs/ARCHITECTURE.md)."""
    return tuple(c for i in range(1, n_tubes + 1) for c in (f"alpha{i}_rad", f"rho{i}_m"))


def task_columns(n_tubes: int) -> tuple[str, str]:
    """The paper's task joints on n tubes: the innermost angle and ρ = ρ<n−1> = ρ<n>."""
    return (f"alpha{n_tubes}_rad", "rho_m")


JOINT_COLUMNS = joint_columns(3)  # the prototype's (Table I: three tubes)
TASK_COLUMNS = task_columns(3)  # the paper's task joints, ρ2 = ρ3 = ρ
_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f", ""}


class LogError(ValueError):
    """A log that cannot be read: names the file, the row and the column or value."""


@dataclass
class CalibrationLog:
    """Control iterations in the order they ran (N rows).

    ``q_commanded`` (N, 2n) rad / m for n tubes: the joints commanded (after the velocity and
    joint limits); ``q_measured`` (N, 2n): what the stages reported (NaN where the log has none);
    ``tip_px`` (N, 2): the tracked tip (x column, y row) px; ``lost`` (N,) bool: the tracker had
    lost the tip (its position is then not a measurement); ``t_s`` (N,) s since the first row
    (NaN where unknown); ``score`` (N,) the tracker's NCC peak (NaN where unknown);
    ``true_tip_px`` (N, 2): the true fiber end, only in simulated logs (else None).
    """

    q_commanded: np.ndarray
    tip_px: np.ndarray
    lost: np.ndarray
    pixel_size_um: tuple[float, float]
    q_measured: np.ndarray | None = None
    t_s: np.ndarray | None = None
    score: np.ndarray | None = None
    true_tip_px: np.ndarray | None = None
    source: str = "<memory>"
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        q = np.asarray(self.q_commanded, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] % 2 or not 2 <= q.shape[1] <= 2 * MAX_TUBES:
            raise LogError(f"{self.source}: q_commanded has shape {q.shape}; it must be (N, 2n) "
                           f"for a robot of n = 1 to {MAX_TUBES} tubes")  # fmt: skip
        self.q_commanded = q
        n = q.shape[0]
        self.tip_px = np.asarray(self.tip_px, dtype=np.float64).reshape(n, 2)
        self.lost = np.asarray(self.lost, dtype=bool).reshape(n)
        nan_q, nan1 = np.full(q.shape, np.nan), np.full(n, np.nan)
        self.q_measured = nan_q if self.q_measured is None else np.asarray(
            self.q_measured, dtype=np.float64).reshape(q.shape)  # fmt: skip
        self.t_s = nan1 if self.t_s is None else np.asarray(self.t_s, np.float64).reshape(n)
        self.score = nan1.copy() if self.score is None else np.asarray(
            self.score, np.float64).reshape(n)  # fmt: skip
        if self.true_tip_px is not None:
            self.true_tip_px = np.asarray(self.true_tip_px, dtype=np.float64).reshape(n, 2)

    def __len__(self) -> int:
        return int(self.q_commanded.shape[0])

    @property
    def n_tubes(self) -> int:
        """The logged robot's number of tubes (q has 2 joints per tube)."""
        return int(self.q_commanded.shape[1] // 2)

    @property
    def tip_um(self) -> np.ndarray:
        """Tracked tip (N, 2) µm (px × pitch from the centre of pixel (0, 0))."""
        return self.tip_px * np.asarray(self.pixel_size_um)

    @property
    def usable(self) -> np.ndarray:
        """Rows whose tip is a measurement: not lost and finite (N,) bool."""
        return ~self.lost & np.all(np.isfinite(self.tip_px), axis=1)

    def head(self, n: int) -> CalibrationLog:
        """The first ``n`` rows."""
        opt = None if self.true_tip_px is None else self.true_tip_px[:n]
        return CalibrationLog(self.q_commanded[:n], self.tip_px[:n], self.lost[:n],
                              self.pixel_size_um, self.q_measured[:n], self.t_s[:n],
                              self.score[:n], opt, self.source, dict(self.meta))  # fmt: skip


# ---- writing --------------------------------------------------------------------------------
def _bench_columns(with_truth: bool, n_tubes: int) -> list[str]:
    cols = ["iteration", "t_s"]
    joints = joint_columns(n_tubes)
    cols += [f"cmd_{c}" for c in joints] + [f"meas_{c}" for c in joints]
    cols += ["tip_x_px", "tip_y_px", "tip_x_um", "tip_y_um", "score", "lost"]
    return cols + (["true_tip_x_px", "true_tip_y_px"] if with_truth else [])


def write_bench_log(path: str | Path, log: CalibrationLog, note: str = "") -> Path:
    """Write ``log`` as a bench log (format ``FORMAT_VERSION``); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    px_x, px_y = log.pixel_size_um
    truth = log.true_tip_px is not None
    with path.open("w", newline="") as f:
        f.write(f"# {FORMAT_NAME}, format {FORMAT_VERSION}\n")
        f.write("# units: t_s s; alpha rad; rho m (stage displacement from home); tip px (x "
                "column, y row); tip um = px x pitch from the centre of pixel (0, 0)\n")
        f.write(f"# pixel_size_um: {px_x!r} {px_y!r}\n")
        for key, value in log.meta.items():
            f.write(f"# {key}: {value}\n")
        if note:
            f.write(f"# note: {note}\n")
        w = csv.writer(f)
        w.writerow(_bench_columns(truth, log.n_tubes))
        um = log.tip_um
        for i in range(len(log)):
            row: list[object] = [i, _num(log.t_s[i])]
            row += [repr(float(v)) for v in log.q_commanded[i]]
            row += [_num(v) for v in log.q_measured[i]]
            row += [_num(v) for v in (*log.tip_px[i], *um[i], log.score[i])]
            row.append(int(bool(log.lost[i])))
            if truth:
                row += [_num(v) for v in log.true_tip_px[i]]
            w.writerow(row)
    return path


def _num(v: float) -> str:
    return "" if not math.isfinite(float(v)) else repr(float(v))


# ---- reading --------------------------------------------------------------------------------
def read_log(path: str | Path, pixel_size_um: Sequence[float]) -> CalibrationLog:
    """Read a bench log, a plain CSV or a bridge iteration log (see the module docstring).

    ``pixel_size_um`` (x, y) is the image's pixel pitch, used for µm-only logs; a bench log
    whose header states another pitch is refused. Raises :class:`LogError` naming the file, the
    row and the column for a missing column, a non-numeric value or an empty log, and
    :class:`FileNotFoundError` for a missing file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration log {path} does not exist")
    lines = path.read_text().splitlines()
    meta: dict[str, str] = {}
    body: list[str] = []
    for line in lines:
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                meta[key.strip()] = value.strip()
            elif line[1:].strip():
                meta.setdefault("format", line[1:].strip())
        elif line.strip():
            body.append(line)
    if not body:
        raise LogError(f"{path}: empty log (no header row and no data rows)")
    reader = csv.DictReader(body)
    header = [h.strip() for h in (reader.fieldnames or [])]
    rows = [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in reader]
    if not rows:
        raise LogError(f"{path}: empty log (a header row {header} but no data rows)")
    pitch = (float(pixel_size_um[0]), float(pixel_size_um[1]))
    if "cmd_alpha1_rad" in header:
        log = _read_bench(path, header, rows, meta, pitch)
    elif "tracked_x_px" in header:
        log = _read_bridge(path, header, rows, pitch)
    else:
        log = _read_plain(path, header, rows, pitch)
    log.source, log.meta = str(path), meta
    return log


def _require(path: Path, header: Iterable[str], needed: Iterable[str], what: str) -> None:
    missing = [c for c in needed if c not in header]
    if missing:
        raise LogError(f"{path}: missing column(s) {missing} for a {what} "
                       f"(columns found: {list(header)}; formats: docs/calibration.md)")


def _float(path: Path, row: int, col: str, text: str, blank_ok: bool = False) -> float:
    if text == "" and blank_ok:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise LogError(f"{path}: row {row}, column {col!r}: {text!r} is not a number") from None
    if not math.isfinite(value) and not blank_ok:
        raise LogError(f"{path}: row {row}, column {col!r}: {text!r} is not a finite number")
    return value


def _bool(path: Path, row: int, col: str, text: str) -> bool:
    t = text.lower()
    if t in _TRUE:
        return True
    if t in _FALSE:
        return False
    raise LogError(f"{path}: row {row}, column {col!r}: {text!r} is not a flag (0/1, true/false)")


def _column(path: Path, rows: list[dict[str, str]], col: str, blank_ok: bool = False
            ) -> np.ndarray:
    # data rows count from 1 (the header row is row 0)
    return np.array([_float(path, i + 1, col, r.get(col, ""), blank_ok)
                     for i, r in enumerate(rows)])  # fmt: skip


def _flags(path: Path, rows: list[dict[str, str]], col: str) -> np.ndarray:
    return np.array([_bool(path, i + 1, col, r.get(col, "")) for i, r in enumerate(rows)])


def _read_bench(path: Path, header: list[str], rows: list[dict[str, str]],
                meta: dict[str, str], pitch: tuple[float, float]) -> CalibrationLog:
    fmt = meta.get("format", "")
    if FORMAT_NAME in fmt:
        version = fmt.rsplit("format", 1)[-1].strip()
        if version != str(FORMAT_VERSION):
            raise LogError(f"{path}: {FORMAT_NAME} format {version!r}; this version reads "
                           f"format {FORMAT_VERSION}")
    if "pixel_size_um" in meta:
        try:
            stated = tuple(float(v) for v in meta["pixel_size_um"].split())
        except ValueError:
            raise LogError(f"{path}: header pixel_size_um {meta['pixel_size_um']!r} is not two "
                           "numbers") from None
        if len(stated) != 2 or not np.allclose(stated, pitch, rtol=1e-6):
            raise LogError(f"{path}: the log's pixel_size_um {stated} differs from the "
                           f"config's {pitch}: calibrate with the imaging config of that bench")
    joints = joint_columns(_tube_count(header, "cmd_alpha{}_rad"))
    cmd = [f"cmd_{c}" for c in joints]
    _require(path, header, [*cmd, "lost"], FORMAT_NAME)
    q = np.stack([_column(path, rows, c) for c in cmd], axis=1)
    meas = [f"meas_{c}" for c in joints]
    qm = (np.stack([_column(path, rows, c, blank_ok=True) for c in meas], axis=1)
          if all(c in header for c in meas) else None)  # fmt: skip
    lost = _flags(path, rows, "lost")
    tip = _tip(path, header, rows, pitch, ("tip_x_px", "tip_y_px"), ("tip_x_um", "tip_y_um"),
               lost)
    t = _column(path, rows, "t_s", blank_ok=True) if "t_s" in header else None
    score = _column(path, rows, "score", blank_ok=True) if "score" in header else None
    truth = None
    if "true_tip_x_px" in header and "true_tip_y_px" in header:
        truth = np.stack([_column(path, rows, c, blank_ok=True)
                          for c in ("true_tip_x_px", "true_tip_y_px")], axis=1)  # fmt: skip
    return CalibrationLog(q, tip, lost, pitch, qm, t, score, truth)


def _tip(path: Path, header: list[str], rows: list[dict[str, str]], pitch: tuple[float, float],
         px: tuple[str, str], um: tuple[str, str], lost: np.ndarray) -> np.ndarray:
    """Tip (N, 2) px from the px columns if present, else the µm ones; a lost row may be blank."""
    if all(c in header for c in px):
        cols, scale = px, (1.0, 1.0)
    elif all(c in header for c in um):
        cols, scale = um, pitch
    else:
        raise LogError(f"{path}: missing tip columns: need {list(px)} or {list(um)} "
                       f"(columns found: {header}; formats: docs/calibration.md)")
    out = np.stack([_column(path, rows, c, blank_ok=True) / s
                    for c, s in zip(cols, scale, strict=True)], axis=1)  # fmt: skip
    bad = ~lost & ~np.all(np.isfinite(out), axis=1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise LogError(f"{path}: row {i + 1}: the tip {cols} is blank on a row not flagged lost")
    return out


def _task_q(u: np.ndarray, n_tubes: int) -> np.ndarray:
    """Joints (N, 2n) of the paper's task inputs u (N, 2) = (α<n>, ρ), the rest at home: the
    task's joint set (:func:`~ctr_oct_env.joints.paper_joint_set`)."""
    return u @ paper_joint_set(n_tubes).matrix.T


def _tube_count(header: list[str], pattern: str) -> int:
    """The most tubes i (1 to 4) whose column ``pattern.format(i)`` the header has (0: none)."""
    return max([i for i in range(1, MAX_TUBES + 1) if pattern.format(i) in header], default=0)


def _read_plain(path: Path, header: list[str], rows: list[dict[str, str]],
                pitch: tuple[float, float]) -> CalibrationLog:
    n = _tube_count(header, "alpha{}_rad")
    if n and all(c in header for c in joint_columns(n)):
        q = np.stack([_column(path, rows, c) for c in joint_columns(n)], axis=1)
    elif n >= 2 and "rho_m" in header and _tube_count(header, "rho{}_m") == 0:
        q = _task_q(np.stack([_column(path, rows, c) for c in task_columns(n)], axis=1), n)
    else:
        raise LogError(f"{path}: no joint columns of a robot: a plain log needs every joint "
                       f"of its n tubes ({list(JOINT_COLUMNS)} for three) or the paper's task "
                       f"joints ({list(TASK_COLUMNS)} for three, alpha<n>_rad for n) (columns "
                       f"found: {header}; formats: docs/calibration.md)")
    lost = _flags(path, rows, "lost") if "lost" in header else np.zeros(len(rows), bool)
    tip = _tip(path, header, rows, pitch, ("x_px", "y_px"), ("x_um", "y_um"), lost)
    return CalibrationLog(q, tip, lost, pitch)


def _read_bridge(path: Path, header: list[str], rows: list[dict[str, str]],
                 pitch: tuple[float, float]) -> CalibrationLog:
    _require(path, header, ["tracked_x_px", "tracked_y_px", "lost", *TASK_COLUMNS],
             "bridge iteration log")
    a3 = _column(path, rows, "alpha3_rad", blank_ok=True)
    rho = _column(path, rows, "rho_m", blank_ok=True)
    tip = np.stack([_column(path, rows, c) for c in ("tracked_x_px", "tracked_y_px")], axis=1)
    lost = _flags(path, rows, "lost")
    score = _column(path, rows, "score", blank_ok=True) if "score" in header else None
    t = (_column(path, rows, "t_frame_us", blank_ok=True) * 1e-6
         if "t_frame_us" in header else None)  # fmt: skip
    return _bridge_log(str(path), a3, rho, tip, lost, score, t, pitch)


def _bridge_log(source: str, a3: np.ndarray, rho: np.ndarray, tip: np.ndarray,
                lost: np.ndarray, score: np.ndarray | None, t: np.ndarray | None,
                pitch: tuple[float, float]) -> CalibrationLog:
    """Rows of the bridge's iterations: row i was measured at the command of row i − 1."""
    keep = np.zeros(len(a3), dtype=bool)
    keep[1:] = np.isfinite(a3[:-1]) & np.isfinite(rho[:-1])
    if not np.any(keep):
        raise LogError(f"{source}: no row of this bridge log follows a command (alpha3_rad, "
                       "rho_m blank): nothing to calibrate on")
    q = np.zeros((len(a3), 6))
    q[1:] = _task_q(np.stack([a3[:-1], rho[:-1]], axis=1), 3)
    idx = np.flatnonzero(keep)
    t0 = None if t is None else t[idx] - t[idx[0]]
    return CalibrationLog(q[idx], tip[idx], lost[idx], pitch, None, t0,
                          None if score is None else score[idx], source=source)


def from_bridge_records(records: Sequence[object], pixel_size_um: Sequence[float],
                        source: str = "bridge run") -> CalibrationLog:
    """A log of the bridge controller's iteration records (``IterationRecord``: duck-typed,
    ``tracked_x_px``, ``tracked_y_px``, ``lost``, ``score``, ``t_frame_us``, ``alpha3_rad``,
    ``rho_m``), joints as in the bridge iteration log (row i at row i − 1's command)."""
    def arr(name: str) -> np.ndarray:
        return np.array([np.nan if getattr(r, name) is None else float(getattr(r, name))
                         for r in records])  # fmt: skip

    tip = np.stack([arr("tracked_x_px"), arr("tracked_y_px")], axis=1)
    lost = np.array([bool(r.lost) for r in records])  # type: ignore[attr-defined]
    pitch = (float(pixel_size_um[0]), float(pixel_size_um[1]))
    return _bridge_log(source, arr("alpha3_rad"), arr("rho_m"), tip, lost, arr("score"),
                       arr("t_frame_us") * 1e-6, pitch)  # fmt: skip
