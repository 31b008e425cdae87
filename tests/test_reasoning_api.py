"""The reasoning package's public names stay what they were when it imported eagerly."""

import subprocess
import sys


def test_relabel_is_the_function_whichever_import_comes_first():
    code = ("import reground_ppl.reasoning.relabel, inspect; from reground_ppl.reasoning import relabel, "
            "BeliefState; import reground_ppl.reasoning as r; "
            "assert inspect.isfunction(relabel) and r.relabel is relabel and inspect.isclass(BeliefState); "
            "import sys; m = sys.modules['reground_ppl.reasoning.relabel']; assert m.relabel is relabel")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_limits_import_without_torch():
    code = "import sys; import reground_ppl.reasoning.limits; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
