"""Generate ``vtol_formation.py`` from ``vtol_formation.xml`` with pymavlink's mavgen.

The XML includes pymavlink's own ``common.xml`` (shipped in ``pymavlink/dialects/v20``), so the
generated module has every common message plus the formation-upload protocol.

    python -m autopilot.dialect.generate [OUT_DIR]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def generate(out_dir: Path = HERE) -> Path:
    import pymavlink
    from pymavlink.generator import mavgen

    defs = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        for name in ("common.xml", "standard.xml", "minimal.xml"):
            if (defs / name).is_file():
                shutil.copy(defs / name, t / name)
        shutil.copy(HERE / "vtol_formation.xml", t / "vtol_formation.xml")
        opts = mavgen.Opts(str(t / "vtol_formation"), wire_protocol="2.0", language="Python3", validate=False)
        mavgen.mavgen(opts, [str(t / "vtol_formation.xml")])
        out = out_dir / "vtol_formation.py"
        shutil.copy(t / "vtol_formation.py", out)
    return out


if __name__ == "__main__":
    print(generate(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE))
