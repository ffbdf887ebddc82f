"""``usdretarget check FILE``: validate a USD file (UsdValidation + usdretarget's own checks).

Prints one line per issue (``severity: path [@ time]: message [code]``). Exit code 0 when there is no
error or warning, 1 when there is (including a sublayer, reference or payload that is missing, truncated or
not USD: reported as ``usdretarget:UnreadableLayer`` naming the file), 2 for bad input (FILE itself missing or
not a readable USD file).
"""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check",
        help="validate a USD file with UsdValidation and usdretarget's checks (exit 1 on issues)",
        description=(
            "Validate FILE: every validator of pxr.UsdValidation (stage metadata, composition errors, "
            "schema type mismatches, UsdGeom/UsdSkel/UsdShade rules, ...) plus usdretarget's checks (our "
            "schema types resolve, marker sets are time-sampled Points with one point per name, no NaN or "
            "inf, model layers read back, every sublayer/reference/payload readable). Exit code 0 clean, 1 errors "
            "or warnings (an unreadable or truncated layer that FILE composes is an error naming that layer), "
            "2 bad input (FILE itself missing, truncated or not USD)."
        ),
    )
    p.add_argument("file", metavar="FILE", nargs="?", help="USD file to validate")
    p.add_argument("--skip", action="append", default=[], metavar="VALIDATOR",
                   help="skip a UsdValidation validator by name (repeatable)")
    p.add_argument("--no-usd-validators", action="store_true", help="run only usdretarget's checks")
    p.add_argument("--list-validators", action="store_true", help="list the UsdValidation validators and exit")
    p.add_argument("--json", action="store_true", help="print the issues as a JSON list")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.usd.check import check_file, usd_validator_names

    if args.list_validators:
        for name in usd_validator_names():
            print(name)
        return 0
    if not args.file:
        raise InputError("check: a USD FILE to validate is required")
    issues = check_file(args.file, usd_validators=not args.no_usd_validators, skip=args.skip)
    if args.json:
        json.dump([{"severity": i.severity, "code": i.code, "path": i.path, "time": i.time, "message": i.message}
                   for i in issues], sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for issue in issues:
            print(issue)
        counts = {s: sum(i.severity == s for i in issues) for s in ("error", "warning", "info")}
        print(f"{args.file}: {counts['error']} error(s), {counts['warning']} warning(s), {counts['info']} info"
              if issues else f"{args.file}: no issues")
    return 1 if any(i.severity in ("error", "warning") for i in issues) else 0
