"""Regenerate schemas/generatedSchema.usda and plugInfo.json from schema.usda.

Runs ``python -m pxr.Usd.usdGenSchema`` (needs jinja2) on the codeless schema into a fresh
temporary folder, fills the ``@PLUG_INFO_*@`` placeholders for a resource-only plugin whose
files sit beside plugInfo.json, and copies both files into the output folder (the package's
schemas folder by default). ``tests/usd/test_schemas.py`` checks that regenerating changes nothing.

Usage:  python tools/regenerate_schemas.py [--out DIR] [--check]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parents[1] / "schemas"
GENERATED = ("generatedSchema.usda", "plugInfo.json")
PLACEHOLDERS = {
    '"LibraryPath": "@PLUG_INFO_LIBRARY_PATH@"': '"LibraryPath": ""',
    '"ResourcePath": "@PLUG_INFO_RESOURCE_PATH@"': '"ResourcePath": "."',
    '"Root": "@PLUG_INFO_ROOT@"': '"Root": "."',
}


def generate(schema_path: Path = SCHEMA_DIR / "schema.usda") -> dict[str, str]:
    """Run usdGenSchema on ``schema_path``; return {file name: text} of the generated files."""
    with tempfile.TemporaryDirectory(prefix="usdretarget_genschema_") as tmp:
        proc = subprocess.run(
            [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(schema_path), tmp],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"usdGenSchema failed on {schema_path}:\n{proc.stderr}")
        texts = {name: (Path(tmp) / name).read_text(encoding="utf-8") for name in GENERATED}
    plug = texts["plugInfo.json"]
    for old, new in PLACEHOLDERS.items():
        if old not in plug:
            raise RuntimeError(f"usdGenSchema output lacks the placeholder {old}")
        plug = plug.replace(old, new)
    texts["plugInfo.json"] = plug
    return texts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SCHEMA_DIR, help="folder to write into")
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed files differ")
    args = parser.parse_args(argv)
    texts = generate()
    stale = [n for n, t in texts.items() if not (args.out / n).is_file()
             or (args.out / n).read_text(encoding="utf-8") != t]
    if args.check:
        for name in stale:
            sys.stderr.write(f"{args.out / name} is out of date: run tools/regenerate_schemas.py\n")
        return 1 if stale else 0
    for name in stale:
        (args.out / name).write_text(texts[name], encoding="utf-8")
        sys.stdout.write(f"wrote {args.out / name}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
