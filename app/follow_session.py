"""One follow session: the follow loop with its flight recorder and annotated video, built in one place and
ended in one order.

``sglafollow run`` (a real camera and autopilot), the closed-loop flights (:mod:`sim_replay.flights.closed_loop`) and
the benchmark replay through the link (:mod:`sim_replay.flights.link_replay`) all fly through a
:class:`FollowSession`: the recorder gets a typed :class:`app.flight_record.RecordHeader`, the video the
header's image size, and :meth:`FollowSession.end` shuts them down as a flight must end: the loop first (brake
once, release the gimbal, tell the ground station why), then the caller's own step (un-pause a paced mock so
it applies the brake; close the link and the camera), then the record's footer, then the video, each even when
an earlier step failed, so nothing written is lost.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

from app.flight_record import FlightRecorder, RecordHeader
from app.follow_loop import FollowLoop, LoopConfig
from app.mavlink.link import AutopilotLink
from control.follow import Follower
from tracker.interface import Tracker


class FollowSession:
    """The follow loop of one flight with its outputs.

    Args:
        tracker: the tracker (built from the flight's tracker specification).
        header: what the record's header says; its ``control`` configuration also builds the follower and its
            ``image_size`` sizes the video.
        link: the app's link to the autopilot.
        loop_config: the loop's options (default :class:`LoopConfig`).
        record_path: the flight record to write (None: no record).
        video_path: the annotated video to write (None: no video).
        video_fps: the video's frame rate (Hz).

    Attributes:
        loop: the :class:`FollowLoop` to feed frames to.
        recorder: the :class:`FlightRecorder`, or None.
    """

    def __init__(self, tracker: Tracker, header: RecordHeader, link: AutopilotLink, *,
                 loop_config: Optional[LoopConfig] = None, record_path: Optional[str | Path] = None,
                 video_path: Optional[str | Path] = None, video_fps: float = 30.0) -> None:
        self.recorder = FlightRecorder(record_path, header) if record_path is not None else None
        self.video = None
        try:
            if video_path is not None:
                from app.annotate import AnnotatedVideoWriter

                self.video = AnnotatedVideoWriter(video_path, video_fps, header.image_size)
            self.loop = FollowLoop(tracker, Follower(header.control), link=link, config=loop_config or LoopConfig(),
                                   recorder=self.recorder, video=self.video)
        except BaseException:
            if self.recorder is not None:
                self.recorder.close("set-up failed")
            raise

    def end(self, t_s: float, ended: str, announce: str, *, then: Optional[Callable[[], None]] = None,
            dropped_frames: Optional[Callable[[], int]] = None) -> None:
        """End the session: the loop's shutdown at ``t_s`` (seconds, the flight's clock) with ``announce`` as the
        reason the ground station and the follow state get, then ``then()``, then the record's footer with
        ``ended`` and ``dropped_frames()`` (read at that point; default 0), then the video. A step that raises
        does not skip the later ones; the first error propagates."""
        try:
            try:
                self.loop.shutdown(t_s, announce)
            finally:
                if then is not None:
                    then()
        finally:
            try:
                if self.recorder is not None:
                    self.recorder.close(ended, dropped_frames=dropped_frames() if dropped_frames else 0)
            finally:
                if self.video is not None:
                    self.video.close()
