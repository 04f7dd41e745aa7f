"""markerfill: fill gaps in optical motion-capture marker data, on numpy arrays.

The same C++ code as the ``markerfill`` command line (``markerfill fill``, ``evaluate``) and the
``markerfilld`` daemon, with numpy arrays in and out:

    import markerfill
    trial = markerfill.read("walk.c3d")          # positions: (frames, markers, 3) float64
    result = markerfill.fill(trial)              # as `markerfill fill walk.c3d out.c3d`
    result.positions, result.states, result.sd   # (T, N, 3), (T, N) uint8, (T, N)
    markerfill.write("filled.c3d", trial.with_fill(result))

Frame by frame (as ``markerfill fill --lag``): ``StreamingFiller``. Live streams of the daemon:
``Subscriber`` and ``Producer`` (ZeroMQ, needs python3-zmq; or a fleet's Redis, redis://,
needs python3-redis); the wire decoder is ``markerfill.wire``.

Errors raise ``markerfill.Error`` (a ValueError) with the command line's one-line message,
the flags it names spelled as this package's arguments; a missing input file raises
FileNotFoundError.
"""

from __future__ import annotations

import dataclasses
import enum
import errno
import os
import warnings
from typing import Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._core import Error, StreamFrame

__version__: str = _core.__version__

__all__ = [
    "Error", "State", "Predictor", "Trial", "FillResult", "StreamFrame", "StreamingFiller",
    "read", "write", "fill", "evaluate", "evaluation_methods", "Subscriber", "Producer",
]

PathLike = Union[str, "os.PathLike[str]"]


class State(enum.IntEnum):
    """What the filler did with one marker sample: the values of every ``states`` array of
    this package (``fill``, ``StreamingFiller``, files, and the frames ``Subscriber`` yields)."""

    OBSERVED = 0    # measured; position passed through unchanged
    FILLED = 1      # missing in the input, estimated by the model
    COASTED = 2     # missing, and no marker was observed in the frame: model prediction
    UNFILLABLE = 3  # the model has no information on this marker (position NaN)
    MISSING = 4     # missing and not estimated (streaming: no model yet)
    REJECTED = 5    # live: the daemon rejected the input sample as implausible; position estimated
    SOURCE_FILLED = 6  # live: estimated by the capture system itself (e.g. Motive's solver)


class Predictor(enum.IntFlag):
    """Bits of ``predictors`` arrays: which predictors contributed to a filled sample."""

    NONE = 0
    SUBSPACE = 1
    RELATIONAL = 2
    SPLINE = 4
    LOCAL = 8
    EXEMPLAR = 16


@dataclasses.dataclass
class Trial:
    """A marker recording.

    positions: (frames, markers, 3) float64 in ``units``; NaN = missing.
    labels: one name per marker. rate: frames per second (0 = unknown).
    units: length unit as the file names it ("mm", "m", ...; "" = unknown, mm assumed).
    states / sd: (frames, markers) per-sample State and 1-sigma (in ``units``), or None.
    The other fields carry file metadata so that ``write`` can store it back.
    c3d_source: the bytes of the C3D file the trial was read from (None for other formats).
    ``write`` to C3D carries it through: header, parameters, analog data and events stay as
    they were; only the point samples that differ from the file are rewritten (filled ones as
    valid points with residual 0). ``c3d_parameters``, ``analog``, ``analog_labels``,
    ``analog_rate`` and ``events`` decode it.
    """

    positions: np.ndarray
    labels: List[str]
    rate: float = 0.0
    units: str = "mm"
    states: Optional[np.ndarray] = None
    sd: Optional[np.ndarray] = None
    first_frame: int = 1
    residuals: Optional[np.ndarray] = None
    residual_step: float = 0.0
    descriptions: List[str] = dataclasses.field(default_factory=list)
    source_format: str = ""
    c3d_source: Optional[bytes] = dataclasses.field(default=None, repr=False)

    @property
    def frame_count(self) -> int:
        return int(self.positions.shape[0])

    @property
    def marker_count(self) -> int:
        return int(self.positions.shape[1])

    def __repr__(self) -> str:
        rate = f"{self.rate:g} Hz" if self.rate else "rate unknown"
        missing = int(np.isnan(self.positions).any(axis=2).sum())
        return (f"<Trial {self.frame_count} frames x {self.marker_count} markers, {rate}, "
                f"unit {self.units or '?'}, {missing} missing samples>")

    def _c3d(self) -> Optional[dict]:
        return None if self.c3d_source is None else _core.c3d_contents(self.c3d_source)

    @property
    def c3d_parameters(self) -> Optional[bytes]:
        """The raw C3D parameter section (all groups, as stored), or None."""
        c3d = self._c3d()
        return None if c3d is None else c3d["parameter_section"]

    @property
    def analog(self) -> Optional[np.ndarray]:
        """(samples, channels) C3D analog values as stored (ANALOG:SCALE / OFFSET not
        applied; samples = frames x analog samples per frame), or None."""
        c3d = self._c3d()
        return None if c3d is None else c3d["analog"]

    @property
    def analog_labels(self) -> List[str]:
        c3d = self._c3d()
        return [] if c3d is None else c3d["analog_labels"]

    @property
    def analog_rate(self) -> float:
        c3d = self._c3d()
        return 0.0 if c3d is None else c3d["analog_rate"]

    @property
    def events(self) -> List[Tuple[str, str, float]]:
        """C3D events as (context, label, time in s): the EVENT group, else the header's."""
        c3d = self._c3d()
        return [] if c3d is None else [tuple(e) for e in c3d["events"]]

    def marker(self, label: str) -> np.ndarray:
        """(frames, 3) positions of the marker called ``label``."""
        return self.positions[:, self.labels.index(label), :]

    def with_fill(self, result: "FillResult") -> "Trial":
        """A copy with the filled positions, states and sd of ``result`` (as `markerfill fill`
        writes them)."""
        return dataclasses.replace(self, positions=result.positions, states=result.states,
                                   sd=result.sd)


@dataclasses.dataclass
class FillResult:
    """What ``fill`` computed, in the unit of its input.

    positions: (frames, markers, 3); NaN only where the state is UNFILLABLE (or MISSING).
    states: (frames, markers) uint8, values of ``State``.
    sd: (frames, markers) per-axis 1-sigma of filled samples, NaN elsewhere.
    predictors: (frames, markers) uint8 ``Predictor`` bits, or None when not recorded.
    report: rank, training_source, filled_samples, unfillable_samples, coasted_frames,
    tolerance; the gap policy: edges ("leave" / "fill", None with lag), max_gap_s (None: no
    cap), left_missing_samples, edge_gap_samples, long_gap_samples, empty_frame_samples (as in
    the command line's summary line).
    """

    positions: np.ndarray
    states: np.ndarray
    sd: np.ndarray
    predictors: Optional[np.ndarray]
    report: dict

    def __repr__(self) -> str:
        frames, markers = self.states.shape
        return (f"<FillResult {frames} frames x {markers} markers, rank {self.report['rank']}, "
                f"{self.report['filled_samples']} filled, "
                f"{self.report['unfillable_samples']} unfillable>")


def read(path: PathLike, units: Optional[str] = None) -> Trial:
    """Reads a C3D, TRC or CSV file, or a lab export (Vicon Nexus trajectory CSV, Qualisys QTM
    TSV, OptiTrack Motive CSV; docs/formats.md), into a Trial: the format by content, else by
    extension.

    Positions stay in the file's own unit (``trial.units``). ``units`` names the unit for files
    that state none (CSV); it never converts. Raises FileNotFoundError when ``path`` does not
    exist, markerfill.Error on a bad file.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), path)
    fields = _core.read_trial(path, units or "")
    return Trial(**fields)


def write(path: PathLike, trial: Trial) -> None:
    """Writes ``trial`` as C3D, TRC, CSV or QTM TSV (by extension; a trial read from a Nexus
    CSV goes to .csv as Nexus CSV), states and sd included where the format holds them. A trial read from C3D (``c3d_source``) is written to C3D as that file
    with only the changed point samples rewritten (analog data, events, parameters kept).
    Raises markerfill.Error when the fields do not fit together or the file cannot be
    written."""
    _core.write_trial(os.fspath(path), list(trial.labels), float(trial.rate), trial.units,
                      int(trial.first_frame), trial.positions, trial.states, trial.sd,
                      trial.residuals, float(trial.residual_step), list(trial.descriptions),
                      trial.source_format, trial.c3d_source)


# Largest |coordinate| below which an array without units= is taken for metres, not mm: a
# capture volume in mm spans hundreds to thousands, one in metres a few units.
_METRE_SCALE_LIMIT = 20.0


def _positions_rate_units(data, rate, units) -> Tuple[np.ndarray, float, str]:
    if isinstance(data, Trial):
        return (data.positions, float(data.rate if rate is None else rate),
                data.units if units is None else units)
    positions = np.asarray(data)
    if units is None and positions.dtype.kind in "fiu" and positions.size:
        finite = np.abs(positions[np.isfinite(positions)])
        largest = float(finite.max()) if finite.size else 0.0
        if 0.0 < largest < _METRE_SCALE_LIMIT:
            raise Error(f"positions look like metres (largest |coordinate| {largest:g}); pass "
                        "units='m' (or units='mm' if they are millimetres)")
    return positions, float(rate or 0.0), "mm" if units is None else units


def fill(data: Union[Trial, np.ndarray], rate: Optional[float] = None, *,
         units: Optional[str] = None, method: Optional[str] = None, lag: Optional[int] = None,
         warmup: Optional[int] = None, tol: Optional[float] = None, rank: Optional[int] = None,
         sigma_r: float = 1e-3, training: str = "auto", process_noise: str = "std",
         model_estimate: bool = False, no_refit: bool = False,
         max_gap_s: Optional[float] = None, edges: Optional[str] = None) -> FillResult:
    """Fills the gaps of a trial exactly as ``markerfill fill`` does.

    data: a Trial, or a (frames, markers, 3) array (NaN = missing) in ``units`` (default mm;
          an array without units= whose largest |coordinate| is below 20 is refused as
          metre-scale: pass units='m', or units='mm' if it really is millimetres).
    rate: frames per second (default: the trial's; 0 = unknown, 120 Hz assumed by streaming).
    Keyword arguments are the command line's flags:
      method   -- the fill method (None: the command line's default)
      lag      -- None: offline (model from the whole trial, full RTS smoother); a number of
                  frames: the streaming computation of markerfilld with this fixed lag
      warmup   -- with lag: frames before the model is learned (default 2 s of frames)
      tol      -- rank rule tolerance in (0, 1) (default 0.0025); excludes rank
      rank     -- fixed subspace rank
      sigma_r  -- measurement noise variance, mm^2
      training -- "auto", "complete" or "all": frames the PCA learns from
      process_noise -- "std" or "var"
      model_estimate -- output the model estimate for observed samples too
      no_refit -- with lag: keep the warm-up model
      max_gap_s -- offline: gaps longer than this many seconds stay missing (None: no cap)
      edges    -- offline: "leave" (default) keeps gaps touching the trial's start or end
                  missing, "fill" extrapolates them
    Offline, frames where no marker is observed are never filled; every sample the gap policy
    left missing has state MISSING and is counted in ``report`` (left_missing_samples =
    edge_gap_samples + long_gap_samples + empty_frame_samples). With ``lag`` every gap is
    filled as markerfilld fills it (max_gap_s / edges are refused).
    Returns a FillResult in the input's unit. The GIL is released while filling.
    Raises markerfill.Error with the command line's message for bad arguments.
    """
    positions, rate_hz, unit = _positions_rate_units(data, rate, units)
    if not unit:
        warnings.warn("the trial states no length unit; assuming mm (pass units=)",
                      stacklevel=2)
    out = _core.fill(positions, rate_hz, unit, lag, warmup, tol, rank, float(sigma_r), training,
                     process_noise, bool(model_estimate), bool(no_refit), method or "",
                     None if max_gap_s is None else float(max_gap_s), edges)
    return FillResult(**out)


class StreamingFiller:
    """The streaming computation of markerfilld (and ``markerfill fill --lag``), frame by frame.

    Learns the model from the first ``warmup`` frames, then filters every frame (live output,
    no delay) and smooths with a fixed lag of ``lag`` frames (smoothed output). Every pushed
    frame yields exactly one live frame and, eventually, one smoothed frame, in order; the
    smoothed frames of a whole trial equal ``fill(trial, lag=lag).``

        filler = markerfill.StreamingFiller(len(labels), rate=100, lag=30)
        for frame in capture():                  # (markers, 3) arrays, NaN = missing
            live, smoothed = filler.push(frame)  # live: StreamFrame; smoothed: list of them
        rest = filler.flush()

    Positions are in ``units`` (default mm). Other keyword arguments as for ``fill``.
    """

    def __init__(self, markers: int, rate: float = 0.0, *, lag: int, units: str = "mm",
                 method: Optional[str] = None, warmup: Optional[int] = None,
                 tol: Optional[float] = None, rank: Optional[int] = None, sigma_r: float = 1e-3,
                 training: str = "auto", process_noise: str = "std",
                 model_estimate: bool = False, no_refit: bool = False):
        self._filler = _core.StreamingFiller(int(markers), float(rate), units, int(lag), warmup,
                                             tol, rank, float(sigma_r), training, process_noise,
                                             bool(model_estimate), bool(no_refit), method or "")
        self.markers = int(markers)
        self.units = units

    def push(self, frame: np.ndarray) -> Tuple[StreamFrame, List[StreamFrame]]:
        """Pushes one (markers, 3) frame; returns its live StreamFrame and the smoothed frames
        that became final (a burst when the first model is fitted)."""
        return self._filler.push(frame)

    def flush(self) -> List[StreamFrame]:
        """End of stream: the remaining smoothed frames."""
        return self._filler.flush()

    @property
    def frames_pushed(self) -> int:
        return self._filler.frames_pushed

    @property
    def rank(self) -> Optional[int]:
        """Rank of the current model, None before the first model."""
        return self._filler.rank

    @property
    def refits(self) -> int:
        return self._filler.refits

    @property
    def lag(self) -> int:
        return self._filler.lag

    @property
    def warmup(self) -> int:
        return self._filler.warmup


def evaluation_methods() -> List[str]:
    """Every method name ``evaluate`` accepts."""
    return list(_core.evaluation_method_names())


def evaluate(trials: Union[PathLike, Trial, Iterable[Union[PathLike, Trial]]], *,
             gaps: str = "12,60,120,240", markers: str = "1,3,6,all", repeats: int = 50,
             seed: int = 1, methods: str = "all", gaps_per_trial: int = 0,
             units: Optional[str] = None) -> List[dict]:
    """``markerfill evaluate``: hides simulated gaps in complete stretches of the trials, fills
    them with every method and compares with the truth.

    trials: file paths and/or Trials. gaps, markers, repeats, seed, methods, gaps_per_trial:
    as the command line's flags (e.g. gaps="0.5s,1s", methods="ours,spline").
    Returns one dict per (gap, markers, method) with gap, markers, method, gaps,
    mean_gap_frames, mean_gap_s, samples, unfilled, mean_mm, rmse_mm, p95_mm, max_mm (None
    without samples), within_1sd, within_2sd (per-axis coverage of the reported 1-sigma, None
    without sd) and sd_samples: the fields of `markerfill evaluate --json`, one record per
    method and condition. Notes the command line prints
    (skipped files or conditions) are issued as warnings.
    """
    if isinstance(trials, (str, os.PathLike, Trial)):
        trials = [trials]
    inputs = []
    for item in trials:
        trial = item if isinstance(item, Trial) else read(item, units)
        name = os.path.basename(os.fspath(item)) if not isinstance(item, Trial) else "trial"
        inputs.append((name, trial.positions, float(trial.rate), trial.units))
    records, notes = _core.evaluate(inputs, gaps, markers, int(repeats), int(seed), methods,
                                    int(gaps_per_trial))
    for note in notes:
        warnings.warn(note, stacklevel=2)
    return records


from .live import Producer, Subscriber  # noqa: E402  (needs the names above)
