"""The command line reads as one: every subcommand has a description, no reST literals in
help, every option that takes a value says what it is, one placeholder per kind of value,
and numbers with a unit say it."""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys

from interact.cli import build_parser, main

UNIT = re.compile(r"(\bs\b|seconds|\bHz\b|per second|\bm\b|metres|\bN\b|degrees|°|pixels|"
                  r"times real time|\bbytes\b|samples per pixel)")


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _walk(child, (*path, name))


def _options(parser: argparse.ArgumentParser):
    return [a for a in parser._actions
            if not isinstance(a, argparse._HelpAction | argparse._VersionAction
                              | argparse._SubParsersAction)]


def test_every_subcommand_has_a_description_and_plain_help():
    for path, parser in _walk(build_parser()):
        assert parser.description, f"interact {' '.join(path)} has no description"
        assert "``" not in parser.format_help(), f"reST literals in interact {' '.join(path)}"


def test_every_option_says_what_it_takes_in_one_placeholder_style():
    for path, parser in _walk(build_parser()):
        where = "interact " + " ".join(path)
        for a in _options(parser):
            if a.nargs == 0:
                continue
            assert a.help, f"{where} {a.option_strings or a.dest}: no help"
            names = set(a.option_strings)
            if names & {"--seconds", "--duration", "--timeout", "--tail"}:
                assert a.metavar == "S", f"{where} {a.option_strings}: seconds are S"
            if "--size" in names:
                assert a.metavar == "WxH", f"{where} --size: sizes are WxH"
            if a.type is float:
                assert UNIT.search(a.help), f"{where} {a.option_strings}: no unit in {a.help!r}"


def test_devices_read_counts_what_it_printed(capsys):
    assert main(["devices", "read", "mock://sine", "--count", "5"]) == 0
    out, err = capsys.readouterr()
    assert len(out.splitlines()) == 5
    assert " samples=5 " in err.splitlines()[-1]


def test_sigterm_prints_the_counters_line_as_ctrl_c_does():
    p = subprocess.Popen([sys.executable, "-m", "interact", "devices", "read", "mock://sine"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline()  # it is reading
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0
    last = err.strip().splitlines()[-1]
    assert last.startswith("# mock://sine: samples=") and " received=" in last
