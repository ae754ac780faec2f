"""The progress bar (tqdm): one line a tenth in a log, one redrawn line on a terminal, silent with no stream."""

from __future__ import annotations

import io
import re

from avdm_uav.progress import Progress, write_line


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _percentages(text: str) -> list[float]:
    return [float(m) for m in re.findall(r"\]\s+([\d.]+)%", text)]


def test_that_a_log_gets_one_line_each_tenth_of_the_way_and_no_carriage_return() -> None:
    log = io.StringIO()
    bar = Progress("sitl hills", stream=log)
    for k in range(1001):
        bar.update(k, 1000)
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and log.getvalue().endswith("\n")
    assert len(lines) == 11 and all(line.startswith("sitl hills [") for line in lines)
    assert _percentages(log.getvalue()) == [10.0 * i for i in range(11)]
    assert lines[5].count("#") == 15 and lines[-1].count("#") == 30 and "eta" in lines[-1]


def test_that_a_log_line_comes_only_when_a_new_tenth_is_reached_whatever_the_units() -> None:
    log = io.StringIO()
    bar = Progress("sitl --realtime", stream=log)
    for elapsed_s in (0.0, 0.3, 0.31, 5.5, 5.6, 12.0, 13.0):  # seconds of a 12 s run, past the end too
        bar.update(elapsed_s, 12.0)
    # 0.3 and 0.31 s are still the first tenth, 5.6 s the fifth as 5.5 s, 13 s is clipped at 100 %
    assert _percentages(log.getvalue()) == [0.0, 45.8, 100.0]
    assert len(log.getvalue().splitlines()) == 3


def test_that_no_stream_says_nothing() -> None:
    bar = Progress("quiet", stream=None)
    bar.update(5, 10)
    bar.update(10, 10)
    bar.close()  # and nothing to fail


def test_that_a_terminal_redraws_one_line_and_ends_it_once() -> None:
    term = _Terminal()
    bar = Progress("gratings", stream=term, min_interval_s=0.0)
    for k in range(0, 101, 5):
        bar.update(k, 100)
    bar.close()
    text = term.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")  # one line, redrawn with carriage returns
    assert text.count("\r") >= 10
    assert text.rstrip().rsplit("\r", 1)[-1].startswith("gratings [##############################] 100.0%")


def test_that_a_line_written_during_a_bar_lands_on_its_own_line() -> None:
    term = _Terminal()
    bar = Progress("sitl hills", stream=term, min_interval_s=0.0)
    bar.update(1, 10)
    write_line("compiling kernels (first run only)", stream=term)
    bar.update(10, 10)
    bar.close()
    lines = [part.rsplit("\r", 1)[-1] for part in term.getvalue().split("\n")]
    assert "compiling kernels (first run only)" in [line.strip() for line in lines]
    assert lines[-2].startswith("sitl hills [") and "100.0%" in lines[-2]
