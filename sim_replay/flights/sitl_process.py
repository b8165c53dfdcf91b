"""Start and stop a real autopilot SITL (ArduPilot Copter or PX4 with the SIH quadrotor) for a test or a tool.

Each instance runs in its own working folder with fresh parameters (ArduPilot ``-w`` wipes the EEPROM;
PX4 keeps ``parameters.bson`` in the working folder, which starts empty), on ports of its own (instance
numbers chosen so that their ports are free), and is always killed by :meth:`SitlProcess.stop` (also on
``with`` exit). The binaries are built by ``tools/sitl/build_ardupilot.sh`` / ``build_px4.sh``; their paths
come from the environment:

* ``ARDUPILOT_SITL``: the ``arducopter`` binary; ``ARDUPILOT_SRC``: the ArduPilot source tree (for
  ``Tools/autotest/default_params``), default: derived from the binary's path (``<src>/build/sitl/bin``).
* ``PX4_SITL``: the PX4 build folder ``build/px4_sitl_default`` (``bin/px4`` and ``etc/`` inside).

Ports: ArduPilot instance ``I`` listens on TCP ``5760 + 10 I`` (pymavlink URL ``tcp:127.0.0.1:PORT``);
PX4 instance ``I`` (0..9) sends its onboard/API link to UDP ``14540 + I`` from ``14580 + I`` (URL
``udpin:127.0.0.1:14540+I``) and has MAVLink system id ``I + 1``.
"""
from __future__ import annotations

import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional


class SitlUnavailable(RuntimeError):
    """The SITL binary is not configured or not usable here (tests skip with this message)."""


class SitlStartError(RuntimeError):
    """The SITL process did not come up (its log tail is in the message)."""


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


@dataclass
class SitlProcess:
    """A running SITL: its process, working folder, log file and the pymavlink URL to reach it."""

    kind: str
    url: str
    system_id: int
    instance: int
    workdir: Path
    log_path: Path
    proc: subprocess.Popen
    _own_workdir: bool = field(default=True, repr=False)

    def log_tail(self, chars: int = 3000) -> str:
        """The last ``chars`` characters of the SITL's console log."""
        try:
            return self.log_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> None:
        """Terminate the process group (SIGTERM, then SIGKILL after ``timeout_s``) and remove the working
        folder if this object created it."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout_s)
        if self._own_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> "SitlProcess":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def ardupilot_paths() -> tuple[Path, Path]:
    """(arducopter binary, ArduPilot source) from ``ARDUPILOT_SITL`` / ``ARDUPILOT_SRC``;
    :class:`SitlUnavailable` naming what is missing."""
    binary = os.environ.get("ARDUPILOT_SITL")
    if not binary:
        raise SitlUnavailable("ARDUPILOT_SITL is not set (path to an arducopter SITL binary built by "
                              "tools/sitl/build_ardupilot.sh)")
    b = Path(binary).expanduser()
    if not (b.is_file() and os.access(b, os.X_OK)):
        raise SitlUnavailable(f"ARDUPILOT_SITL={binary}: not an executable file")
    src_env = os.environ.get("ARDUPILOT_SRC")
    src = Path(src_env).expanduser() if src_env else b.resolve().parents[3]
    if not (src / "Tools/autotest/default_params/copter.parm").is_file():
        raise SitlUnavailable(f"ArduPilot source {src} has no Tools/autotest/default_params/copter.parm "
                              "(set ARDUPILOT_SRC to the source tree)")
    return b, src


def px4_build_dir() -> Path:
    """The PX4 build folder from ``PX4_SITL``; :class:`SitlUnavailable` naming what is missing."""
    value = os.environ.get("PX4_SITL")
    if not value:
        raise SitlUnavailable("PX4_SITL is not set (path to build/px4_sitl_default built by "
                              "tools/sitl/build_px4.sh)")
    d = Path(value).expanduser()
    if not (d / "bin/px4").is_file() or not (d / "etc/init.d-posix/rcS").is_file():
        raise SitlUnavailable(f"PX4_SITL={value}: no bin/px4 and etc/init.d-posix/rcS inside")
    return d


def _wait_log(sitl: SitlProcess, marker: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if marker in sitl.log_tail(200_000):
            return
        if not sitl.alive():
            raise SitlStartError(f"{sitl.kind} SITL exited with code {sitl.proc.returncode}:\n{sitl.log_tail()}")
        time.sleep(0.1)
    sitl.stop()
    raise SitlStartError(f"{sitl.kind} SITL: {marker!r} not in its log within {timeout_s:.0f} s:\n{sitl.log_tail()}")


def _spawn(cmd: list[str], cwd: Path, env: dict[str, str], log_path: Path) -> subprocess.Popen:
    log = open(log_path, "wb")
    try:
        return subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    finally:
        log.close()


def start_ardupilot(gimbal: bool = False, instance: Optional[int] = None, workdir: Optional[Path] = None,
                    speedup: float = 1.0, extra_params: Optional[dict[str, float]] = None,
                    start_timeout_s: float = 30.0) -> SitlProcess:
    """Start ArduPilot Copter SITL (``+`` frame, wiped parameters from ``copter.parm``, plus
    ``copter-gimbal.parm`` (simulated 3-axis servo gimbal) when ``gimbal``). ``extra_params`` are written to a
    parameter file loaded last. Returns once its TCP port listens."""
    binary, src = ardupilot_paths()
    if instance is None:
        candidates = list(range(20, 80))
        random.shuffle(candidates)
        instance = next((i for i in candidates if all(_tcp_free(5760 + 10 * i + k) for k in range(4))), None)
        if instance is None:
            raise SitlStartError("no free ArduPilot SITL instance (TCP 5960..6550 all taken)")
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix="ardupilot-sitl-")) if own else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    params = src / "Tools/autotest/default_params"
    defaults = [str(params / "copter.parm")]
    if gimbal:
        defaults.append(str(params / "copter-gimbal.parm"))
    if extra_params:
        extra = wd / "extra.parm"
        extra.write_text("".join(f"{k} {v}\n" for k, v in extra_params.items()))
        defaults.append(str(extra))
    port = 5760 + 10 * instance
    cmd = [str(binary), "--model", "+", "--speedup", str(speedup), "-I", str(instance), "-w",
           "--defaults", ",".join(defaults), "--serial0", "tcp:0"]
    log_path = wd / "console.log"
    proc = _spawn(cmd, wd, dict(os.environ), log_path)
    sitl = SitlProcess("ardupilot", f"tcp:127.0.0.1:{port}", 1, instance, wd, log_path, proc, own)
    _wait_log(sitl, f"SERIAL0 on TCP port {port}", start_timeout_s)
    return sitl


#: PX4 parameters of a gimbal driven by PX4's own gimbal manager (``gimbal`` module): MAVLink gimbal protocol v2 in
#: (MNT_MODE_IN 4), servo (AUX) outputs (MNT_MODE_OUT 0), stabilised on all axes (MNT_DO_STAB 1, as a servo
#: mount that subtracts the vehicle's lean), a pitch range of -90..+45 deg. SIH simulates no gimbal body: PX4
#: reports the stabilised setpoint as the gimbal's attitude (GIMBAL_DEVICE_ATTITUDE_STATUS, 5 Hz), as it does for
#: any servo gimbal without feedback.
PX4_GIMBAL_PARAMS: dict[str, float] = {"MNT_MODE_IN": 4, "MNT_MODE_OUT": 0, "MNT_DO_STAB": 1,
                                       "MNT_MIN_PITCH": -90, "MNT_MAX_PITCH": 45}


def start_px4(instance: Optional[int] = None, workdir: Optional[Path] = None,
              start_timeout_s: float = 60.0, gimbal: bool = False,
              extra_params: Optional[dict[str, float]] = None) -> SitlProcess:
    """Start PX4 SITL with the SIH quadrotor (airframe 10040 ``sihsim_quadx``) in a working folder without
    ``parameters.bson`` (fresh parameters). ``gimbal`` adds :data:`PX4_GIMBAL_PARAMS` (PX4's gimbal manager on
    servo outputs); ``extra_params`` are set as well, both through PX4's start-up script (``PX4_PARAM_<name>``
    environment variables, applied before its modules start). Returns once its start-up script finished."""
    build = px4_build_dir()
    if instance is None:
        candidates = list(range(1, 10))
        random.shuffle(candidates)
        instance = next((i for i in candidates
                         if _udp_free(14540 + i) and _udp_free(14580 + i) and _udp_free(18570 + i)
                         and not Path(f"/tmp/px4_lock-{i}").exists()), None)
        if instance is None:
            raise SitlStartError("no free PX4 SITL instance 1..9 (UDP 14541..14549 / 14581..14589 taken)")
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix="px4-sitl-")) if own else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    (wd / "parameters.bson").unlink(missing_ok=True)
    (wd / "parameters_backup.bson").unlink(missing_ok=True)
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
    params = {**(PX4_GIMBAL_PARAMS if gimbal else {}), **(extra_params or {})}
    env.update({f"PX4_PARAM_{name}": f"{value:g}" for name, value in params.items()})
    cmd = [str(build / "bin/px4"), "-d", "-i", str(instance), "-w", str(wd), str(build / "etc")]
    log_path = wd / "console.log"
    proc = _spawn(cmd, wd, env, log_path)
    sitl = SitlProcess("px4", f"udpin:127.0.0.1:{14540 + instance}", instance + 1, instance, wd, log_path, proc,
                       own)
    _wait_log(sitl, "Startup script returned successfully", start_timeout_s)
    return sitl


def main(argv: Optional[list[str]] = None) -> int:
    """``python -m sim_replay.flights.sitl_process {ardupilot,px4} [--gimbal] [--instance N]``: start a SITL, print its
    pymavlink URL and system id, and keep it running until interrupted (Ctrl-C / SIGTERM)."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m sim_replay.flights.sitl_process", description=main.__doc__)
    p.add_argument("autopilot", choices=("ardupilot", "px4"))
    p.add_argument("--gimbal", action="store_true", help="ArduPilot: load copter-gimbal.parm (3-axis servo gimbal); PX4: its gimbal manager "
                   "on servo outputs (PX4_GIMBAL_PARAMS)")
    p.add_argument("--instance", type=int, help="instance number (default: a free one; PX4 0 has system id 1)")
    p.add_argument("--workdir", type=Path, help="working folder (default: a temporary one, removed at exit)")
    args = p.parse_args(argv)
    try:
        if args.autopilot == "ardupilot":
            sitl = start_ardupilot(gimbal=args.gimbal, instance=args.instance, workdir=args.workdir)
        else:
            sitl = start_px4(instance=args.instance, workdir=args.workdir, gimbal=args.gimbal)
    except (SitlUnavailable, SitlStartError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    print(f"{sitl.kind} SITL running: url {sitl.url}  system id {sitl.system_id}  folder {sitl.workdir}", flush=True)
    try:
        while sitl.alive():
            time.sleep(0.5)
        print(f"{sitl.kind} SITL exited with code {sitl.proc.returncode}:\n{sitl.log_tail()}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        sitl.stop()


if __name__ == "__main__":
    raise SystemExit(main())
