"""`cpsnav paper sim|wall|fuzzy --out DIR`: each writes PNG figures and a JSON table."""

import argparse
import importlib
import json

from cpsnav.cli import out_folder


def _run(name: str):
    def handler(args: argparse.Namespace) -> int:
        module = importlib.import_module(f"cpsnav.paper.{name}")
        if name == "sim":
            setup = module.load_section7(args.configs or module.SECTION7_DIR)
            table = module.run(out_folder(args.out), setup)
        else:
            table = module.run(out_folder(args.out))
        print(json.dumps(table, indent=2))
        return 0

    return handler


def register(sub: argparse._SubParsersAction) -> None:
    paper = sub.add_parser("paper", help="reproduce the paper's figures")
    which = paper.add_subparsers(dest="paper_command", required=True)
    helps = {
        "sim": "Section VII: the four tracking cases for the switching SMC and the baselines",
        "wall": "Section IV: the infinite wall, analytic and through the image pipeline",
        "fuzzy": "Fig. 8-9: fuzzy membership functions and v_d over depth",
    }
    for name, text in helps.items():
        p = which.add_parser(name, help=text, description=text)
        p.add_argument("--out", required=True, help="output folder for figures and JSON")
        if name == "sim":
            p.add_argument("--configs", metavar="DIR",
                           help="folder of the cases' scenarios section7_<case>.yaml, whose "
                                "set-up the simulations take (default: configs/paper)")
        p.set_defaults(handler=_run(name))
