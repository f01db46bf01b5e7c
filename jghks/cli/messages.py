"""The command line's words for the Python API's, in messages: errors and warnings raised by the
library name keywords (``hodge0='mixed'``); the ``jghks`` command shows its options instead."""

from __future__ import annotations

import re

#: Python spellings in messages -> the options of this command line.
_CLI_WORDS = (
    (re.compile(r"jghks\.load_mesh\(path, repair=True\) \(on the command line: --repair\)"),
     "--repair"),
    (re.compile(r"(?:\bjghks\.)?\bload_mesh\([^()]*\brepair=True\)"), "--repair"),
    (re.compile(r"\brepair=True\b"), "--repair"),
    (re.compile(r"(?:\bjghks\.)?\blargest_component\(\)"), "--largest-component"),
    (re.compile(r"\b(hodge0|bc0|bc1|hodge1_stiffness)=(['\"])([\w.+-]+)\2"),
     lambda m: f"--{m[1].replace('_', '-')} {m[3]}"),
    # a message that gave both spellings now gives one twice: "(--x, --x)" -> "(--x)"
    (re.compile(r"\((--[\w-]+(?: [\w.+-]+)?), \1\)"), r"(\1)"),
)


def cli_words(text: str) -> str:
    """``hodge0='mixed'`` -> ``--hodge0 mixed``, ``repair=True`` -> ``--repair``, ...: what a
    user of the command line types, not the Python API's keywords."""
    for pattern, words in _CLI_WORDS:
        text = pattern.sub(words, text)
    return text
