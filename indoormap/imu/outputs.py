"""Writers of the ``indoormap imu`` outputs (the contract in docs/formats.md)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..output import write_summary
from .fastio import format_columns, write_text_atomic
from .types import ImuRecording, Track

log = logging.getLogger(__name__)


def write_trajectory_tum(path: str | Path, t: np.ndarray, positions: np.ndarray,
                         quat_wxyz: np.ndarray, comment: str = "") -> None:
    """TUM trajectory ``t tx ty tz qx qy qz qw`` (quaternion scalar last, body-to-world)."""
    cols = [t, positions[:, 0], positions[:, 1], positions[:, 2],
            quat_wxyz[:, 1], quat_wxyz[:, 2], quat_wxyz[:, 3], quat_wxyz[:, 0]]
    header = "# t tx ty tz qx qy qz qw (ENU, body-to-world)" + (f"; {comment}" if comment else "")
    write_text_atomic(path, header + "\n", format_columns(cols, [9, 4, 4, 4, 6, 6, 6, 6]))


def write_steps_csv(path: str | Path, track: Track) -> None:
    """``step,t_start,t_end,x,y,z,heading,stride,floor,stair`` (the contract's columns), then
    ``heading_sd``: the EKF's yaw standard deviation (rad) at the end of the stance, when the
    track has it."""
    s = track.steps
    cols = [np.arange(s.n, dtype=float), s.t_start, s.t_end, s.xyz[:, 0], s.xyz[:, 1], s.xyz[:, 2],
            s.heading, s.stride, s.floor.astype(float), s.stair.astype(float)]
    header, digits = "step,t_start,t_end,x,y,z,heading,stride,floor,stair", [0, 6, 6, 4, 4, 4, 5, 4, 0, 0]
    if track.yaw_sd is not None:
        cols.append(track.yaw_sd[np.clip(np.asarray(s.i_end) - 1, 0, len(track.yaw_sd) - 1)])
        header, digits = header + ",heading_sd", digits + [6]
    write_text_atomic(path, header + "\n", format_columns(cols, digits, sep=b","))


def write_zupt_csv(path: str | Path, t: np.ndarray, zv: np.ndarray) -> None:
    """``t,zero_velocity`` per sample."""
    write_text_atomic(path, "t,zero_velocity\n",
                      format_columns([t, zv.astype(float)], [9, 0], sep=b","))


def _plot(path: Path, track: Track, rec_path: str) -> None:
    from .plot import plot_track

    plot_track(path, track.t, track.positions, track.raw_positions, track.steps,
               list(track.segments), list(track.flights), track.zero_velocity,
               title=Path(rec_path).name if rec_path else "walk",
               figures={**track.figures, "warnings": list(track.warnings)})


def _worker_main(conn) -> None:  # pragma: no cover - runs in the child process
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401  (the slow import, done while the parent navigates)

    msg = conn.recv()
    if msg is None:
        return
    path, track, rec_path = msg
    try:
        _plot(Path(path), track, rec_path)
        conn.send("ok")
    except Exception as err:  # reported to the parent, which draws again in-process
        conn.send(f"{type(err).__name__}: {err}")


class PlotWorker:
    """A child process that draws track.png on the second core.

    Started before the long work (it imports matplotlib meanwhile), handed the track when it is
    ready, waited for before summary.json is written. Where ``fork`` is not available, or the
    child fails, the plot is drawn in this process instead.
    """

    def __init__(self) -> None:
        import multiprocessing as mp

        self.proc = None
        if "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            self.conn, child = ctx.Pipe()
            self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
            self.proc.start()
        self.job = None

    def submit(self, path: Path, track: Track, rec: ImuRecording) -> None:
        self.job = (Path(path), _plot_view(track), rec.path)
        if self.proc is not None:
            try:
                self.conn.send((str(self.job[0]), self.job[1], self.job[2]))
            except (OSError, EOFError):
                self.close()

    def wait(self) -> None:
        if self.job is None:
            return
        path, track, rec_path = self.job
        answer = None
        if self.proc is not None:
            try:
                answer = self.conn.recv()
            except (OSError, EOFError):
                answer = "the plot process ended"
            self.proc.join()
            self.proc = None
        if answer != "ok" or not path.exists():
            if answer is not None:
                log.warning("track.png: %s; drawing it here", answer)
            _plot(path, track, rec_path)
        self.job = None

    def close(self) -> None:
        """Stop the child if it was never given work (an error before the outputs)."""
        if self.proc is not None:
            try:
                self.conn.send(None)
            except (OSError, EOFError):
                pass
            self.proc.join(timeout=5)
            if self.proc.is_alive():
                self.proc.terminate()
            self.proc = None

    def __enter__(self) -> "PlotWorker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _plot_view(track: Track) -> Track:
    """The track without what the plot does not draw (smaller to send to the child)."""
    import dataclasses

    return dataclasses.replace(track, quat_wxyz=np.zeros((len(track.t), 4)))


def write_imu_outputs(out: str | Path, track: Track, rec: ImuRecording, config: dict,
                      plot: bool = True, worker: PlotWorker | None = None) -> dict:
    """Write every file of the contract into ``out`` (an existing, empty, temporary folder).

    ``worker``: a :class:`PlotWorker` started earlier draws track.png (else one is started now).
    Returns the summary body that was written.
    """
    out = Path(out)
    figure = None
    if plot:
        figure = worker or PlotWorker()
        figure.submit(out / "track.png", track, rec)
    write_trajectory_tum(out / "trajectory.tum", track.t, track.positions, track.quat_wxyz)
    write_steps_csv(out / "steps.csv", track)
    write_zupt_csv(out / "zupt.csv", track.t, track.zero_velocity)
    body = dict(track.figures)
    body["warnings"] = list(track.warnings)
    body["repairs"] = dict(rec.repairs)
    body["units"] = dict(rec.units)
    body["format"] = rec.fmt
    body["segments"] = [{"first": g.first, "last": g.last, "heading_deg": float(np.degrees(g.heading))}
                        for g in track.segments]
    body["flights"] = [{"first": f.first, "last": f.last, "direction": "up" if f.direction > 0 else "down",
                        "rise_m": f.rise_m} for f in track.flights]
    if figure is not None:
        figure.wait()  # before summary.json: a failed plot must not leave a summary saying all is well
    write_summary(out, body, config, [rec.path] if rec.path else [])
    return body
