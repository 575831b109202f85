"""The KRL program a lab copies to the KRC (static/krl/tactile_fri.src + .dat), parsed: the
handshake indices and values it uses are the driver's (backends/fri_protocol.py), its tool data
is the console's pad (console/model/robot.py), its blocks are balanced and it starts command mode
only on the host's request; and the emulated KRL program (backends/emulators/krl_program.py)
does what the .src does (docs/bringup.md "On the KRC")."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from backends import fri_protocol as fp
from backends.emulators.krl_program import SWITCH_CYCLES, KrlProgram
from console.model import robot

KRL = Path(__file__).resolve().parent.parent / "static" / "krl"
SRC = (KRL / "tactile_fri.src").read_text()
DAT = (KRL / "tactile_fri.dat").read_text()


def code_lines(text: str) -> list[str]:
    """The program's statements: comments (;...) and &-header lines removed, blank lines dropped."""
    out = []
    for line in text.splitlines():
        line = line.split(";", 1)[0].strip()
        if line and not line.startswith("&"):
            out.append(line)
    return out


def dat_ints() -> dict[str, int]:
    return {m[1].upper(): int(m[2]) for m in re.finditer(r"^DECL\s+INT\s+(\w+)\s*=\s*(-?\d+)\s*$", DAT, re.M | re.I)}


def aggregate(name: str) -> dict[str, float]:
    """The numbers of a DECL ... NAME={...} aggregate, nested ones prefixed (CM.X)."""
    m = re.search(rf"^DECL\s+\w+\s+{name}\s*=\s*(\{{.*\}})\s*$", DAT, re.M | re.I)
    assert m, name
    body = m[1]
    out: dict[str, float] = {}
    for nested in re.finditer(r"(\w+)\s*\{([^{}]*)\}", body[1:-1]):
        for k, v in re.findall(r"(\w+)\s+(-?[\d.]+(?:E-?\d+)?)", nested[2], re.I):
            out[f"{nested[1].upper()}.{k.upper()}"] = float(v)
    flat = re.sub(r"\w+\s*\{[^{}]*\}", "", body[1:-1])
    for k, v in re.findall(r"(\w+)\s+(-?[\d.]+(?:E-?\d+)?)", flat, re.I):
        out[k.upper()] = float(v)
    return out


def test_handshake_numbers_are_the_drivers():
    c = dat_ints()
    assert (c["FRM_CMD"], c["FRM_STRATEGY"]) == (fp.KRL_FRM_CMD, fp.KRL_FRM_STRATEGY)
    assert (c["TO_STATUS"], c["TO_STRATEGY"]) == (fp.KRL_TO_STATUS, fp.KRL_TO_STRATEGY)
    assert (c["CMD_START"], c["CMD_STOP"], c["CMD_END"]) == (fp.KRL_CMD_START, fp.KRL_CMD_STOP, fp.KRL_CMD_END)
    assert (c["ST_WAITING"], c["ST_COMMAND"], c["ST_STOPPED"], c["ST_REFUSED"]) == (
        fp.KRL_STATUS_WAITING, fp.KRL_STATUS_COMMAND, fp.KRL_STATUS_STOPPED, fp.KRL_STATUS_REFUSED)
    assert (c["STRAT_JNT_POS"], c["STRAT_CART_IMP"], c["STRAT_JNT_IMP"]) == (
        fp.STRATEGY_JNT_POS, fp.STRATEGY_CART_IMP, fp.STRATEGY_JNT_IMP)
    assert c["FRI_PERIOD_MS"] == 1  # the console's loop and the driver's watchdog assume 1 ms
    # the indices the .src uses are these names, and each array only with its own
    frm = set(re.findall(r"\$FRI_FRM_INT\[(\w+)\]", SRC, re.I))
    to = set(re.findall(r"\$FRI_TO_INT\[(\w+)\]", SRC, re.I))
    assert frm == {"FRM_CMD", "FRM_STRATEGY"} and to == {"TO_STATUS", "TO_STRATEGY"}
    assert re.search(r"friOpen\(\s*FRI_PERIOD_MS\s*\)", SRC, re.I)
    # every name the .src compares with is declared in the .dat
    for name in set(re.findall(r"\b(CMD_\w+|ST_\w+|STRAT_\w+)\b", SRC)):
        assert name.upper() in c, name


def test_blocks_balance_and_calls_come_in_order():
    lines = [ln.upper() for ln in code_lines(SRC)]
    opened: list[str] = []
    pairs = {"IF": "ENDIF", "WHILE": "ENDWHILE", "LOOP": "ENDLOOP", "FOR": "ENDFOR", "SWITCH": "ENDSWITCH", "DEF": "END"}
    for ln in lines:
        word = ln.split("(")[0].split()[0]
        if word in pairs and not (word == "IF" and not ln.endswith("THEN")):
            opened.append(word)
        elif word in pairs.values():
            assert opened and pairs[opened.pop()] == word, ln
        elif word == "ELSE":
            assert opened and opened[-1] == "IF", ln
    assert opened == []
    main = lines[:next(i for i, ln in enumerate(lines) if ln == "END") + 1]
    calls = [re.search(r"FRI(OPEN|START|STOP|CLOSE)\(", ln)[1] for ln in main if re.search(r"FRI(OPEN|START|STOP|CLOSE)\(", ln)]
    assert calls[0] == "OPEN" and calls[-1] == "CLOSE" and calls.count("OPEN") == calls.count("CLOSE") == 1
    assert calls.index("START") < len(calls) - 1 and "STOP" in calls[calls.index("START"):]
    # friStart only after waiting for the host's start, the strategy set and a clean link
    i_start = next(i for i, ln in enumerate(main) if "FRISTART(" in ln)
    before = main[:i_start]
    wait_host = [i for i, ln in enumerate(before) if ln.startswith("WAIT FOR") and "$FRI_FRM_INT[FRM_CMD] == CMD_START" in ln]
    wait_quality = [i for i, ln in enumerate(before) if ln.startswith("WAIT FOR") and "$FRIQUALITY" in ln]
    set_strategy = [i for i, ln in enumerate(before) if ln.startswith("SET_STRATEGY(")]
    assert wait_host and wait_quality and set_strategy
    assert wait_host[-1] < set_strategy[-1] < wait_quality[-1] < i_start
    assert "#UNACCEPTABLE" not in before[wait_quality[-1]] and "#BAD" not in before[wait_quality[-1]]
    # and command mode ends when the host withdraws its start or the KRC leaves CMD
    after = main[i_start:]
    stay = next(ln for ln in after if ln.startswith("WAIT FOR"))
    assert "$FRI_FRM_INT[FRM_CMD] <> CMD_START" in stay and "$FRISTATE <> #CMD" in stay
    assert "$STIFFNESS.STRATEGY = NNEW" in lines  # SET_STRATEGY sets what the host asked


def test_tool_data_is_the_consoles_pad():
    t = aggregate("TOOL_WTS")
    assert t["Z"] == pytest.approx(robot.SENSOR_Z * 1e3) and t["A"] == pytest.approx(math.degrees(robot.PAD_YAW))
    assert (t["X"], t["Y"], t["B"], t["C"]) == (0, 0, 0, 0)
    load = aggregate("LOAD_WTS")
    assert load["M"] == pytest.approx(robot.PAD_MASS)
    assert 0 < load["CM.Z"] < t["Z"]
    home = aggregate("XHOME_TACTILE")
    krc_order = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")  # the LWR's joints 1-7 on the KRC
    np.testing.assert_allclose([home[a] for a in krc_order], np.degrees(robot.Q_HOME), atol=0.01)
    assert "$STIFFNESS.TOOL = TOOL_WTS" in SRC and "$LOAD = LOAD_WTS" in SRC and "$TOOL = TOOL_WTS" in SRC


def _run(prog: KrlProgram, n: int, cmd: int, strategy: int, quality: int = fp.QUALITY_PERFECT,
         in_cmd: bool | None = None, robot_ok: bool = True) -> list[str]:
    acts = []
    for _ in range(n):
        a = prog.step(cmd, strategy, quality, prog.phase == "command" if in_cmd is None else in_cmd, robot_ok)
        if a:
            acts.append(a)
    return acts


def test_the_emulated_program_does_what_the_src_does():
    p = KrlProgram()
    assert _run(p, 500, fp.KRL_CMD_NONE, 0) == [] and p.status == fp.KRL_STATUS_WAITING  # never unasked
    assert _run(p, 500, fp.KRL_CMD_STOP, fp.STRATEGY_JNT_IMP) == []
    assert _run(p, 10, fp.KRL_CMD_START, 99) == [] and p.status == fp.KRL_STATUS_REFUSED
    assert _run(p, 500, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP, quality=fp.QUALITY_BAD) == []  # waits for OK
    assert _run(p, SWITCH_CYCLES - 1, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP) == []
    assert _run(p, 1, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP) == ["start"]
    assert (p.status, p.strategy) == (fp.KRL_STATUS_COMMAND, fp.STRATEGY_JNT_IMP)
    # the KRC leaves CMD by itself: stopped until the host withdraws, then it must ask again
    assert _run(p, 1, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP, in_cmd=False) == ["stop"]
    assert _run(p, 500, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP, in_cmd=False) == []
    assert p.status == fp.KRL_STATUS_STOPPED
    assert _run(p, 1, fp.KRL_CMD_STOP, fp.STRATEGY_JNT_IMP, in_cmd=False) == [] and p.status == fp.KRL_STATUS_WAITING
    assert _run(p, SWITCH_CYCLES, fp.KRL_CMD_START, fp.STRATEGY_JNT_IMP) == ["start"]
    # another strategy while commanding: stop, set, start
    assert _run(p, 1, fp.KRL_CMD_START, fp.STRATEGY_CART_IMP) == ["stop"]
    assert _run(p, SWITCH_CYCLES, fp.KRL_CMD_START, fp.STRATEGY_CART_IMP, in_cmd=False) == ["start"]
    assert p.strategy == fp.STRATEGY_CART_IMP
    # the host stops, then ends the program
    assert _run(p, 1, fp.KRL_CMD_STOP, fp.STRATEGY_CART_IMP) == ["stop"] and p.status == fp.KRL_STATUS_WAITING
    assert _run(p, 1, fp.KRL_CMD_END, 0) == ["close"] and _run(p, 100, fp.KRL_CMD_START, 30) == []
