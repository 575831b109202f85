"""Command-line choices of the hardware backends and the emulators: bad input exits 2 with one line."""
import pytest

from console.cli import main


@pytest.mark.parametrize("argv,msg", [
    (["run", "--backend", "hardware"], "needs --wts-device"),
    (["serve", "--backend", "sensor-only"], "needs --wts-device"),
    (["--backend", "sensor-only"], "needs --wts-device"),  # options alone: serve's
    (["run", "--backend", "sensor-only", "--wts-device", "/dev/null"], "needs the arm and the sensor"),
    (["run", "--backend", "arm-only"], "needs the arm and the sensor"),
    (["run", "--backend", "hardware", "--wts-device", "/dev/x", "--wts-threshold", "5000"], "0-4095"),
])
def test_bad_hardware_choices_exit_2(capsys, argv, msg):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]


@pytest.mark.parametrize("argv", [
    ["run", "--backend", "robot"],
    ["run", "--fri-port", "70000"],
    ["run", "--fri-mode", "position"],
    ["emulate", "krc"],
])
def test_bad_flags_exit_2(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2


@pytest.mark.parametrize("device,argv", [("fri", ["--fault", "meteor@3"]), ("wts", ["--fault", "loss@x"])])
def test_emulator_bad_fault_exits_2(capsys, device, argv):
    assert main(["emulate", device, *argv]) == 2
    assert "fault" in capsys.readouterr().err


def test_unreachable_sensor_fails_with_a_message(capsys, tmp_path):
    import os

    before = (os.sched_getscheduler(0), os.nice(0))
    assert main(["run", "--backend", "hardware", "--wts-device", str(tmp_path / "none"), "--duration", "1"]) == 1
    assert "cannot open" in capsys.readouterr().err
    # the run's real-time priority ends with it: this process (and all it starts later) is not left SCHED_FIFO
    assert (os.sched_getscheduler(0), os.nice(0)) == before
