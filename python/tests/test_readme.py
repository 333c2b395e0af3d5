"""The README's Python example runs as it is (BEAMTWIN_README names the README)."""

import os
import re
import runpy
from pathlib import Path


def test_the_readme_example_runs_as_is_and_writes_its_plot(tmp_path, monkeypatch):
    readme = Path(os.environ["BEAMTWIN_README"]).read_text()
    section = readme.split("\n## From Python\n", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 18
    script = tmp_path / "example.py"
    script.write_text(code)
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(script), run_name="__main__")
    png = (tmp_path / "tap_apf.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
