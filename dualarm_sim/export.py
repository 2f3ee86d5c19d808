"""``python -m dualarm_sim.export``: a scenario's cell in another tool's format.

``mjcf`` writes the cell as MuJoCo's MJCF (:mod:`dualarm_sim.model.mjcf`): open it in MuJoCo's
viewer (``python -m mujoco.viewer --mjcf cell.xml``), or pass it back as ``plant.mjcf``
after editing it (docs/mujoco.md names what the plant reads from it).
"""

from __future__ import annotations

import sys

from dualarm_sim import cli

EXAMPLES = [
    "python -m dualarm_sim.export mjcf --scenario paper -o out/cell   # out/cell/cell.xml",
    "python -m dualarm_sim.export mjcf --scenario three_arms --set plant.solref_timeconst=0.02 -o out/cell3",
    "python -m mujoco.viewer --mjcf out/cell/cell.xml   # MuJoCo's own viewer, on a desktop",
]
#: The file written into the output directory.
FILE = "cell.xml"


def build_parser():
    ap = cli.parser("python -m dualarm_sim.export", "Write a scenario's cell in another tool's format.",
                    EXAMPLES)
    ap.add_argument("format", choices=["mjcf"], help="mjcf: MuJoCo's model format")
    cli.add_scenario(ap)
    cli.add_overrides(ap, "override a parameter first, e.g. plant.timestep=0.0005")
    cli.add_output(ap, "export", help=f"directory {FILE} is written to")
    return ap


@cli.command
def main(argv=None) -> int:
    from dualarm_sim.model.mjcf import cell_xml

    ap = build_parser()
    args = ap.parse_args(argv)
    sc = cli.chosen_scenario("export", args)
    if sc is None:
        return 2
    path = cli.output_dir(ap, args) / FILE
    path.write_text(cell_xml(sc), encoding="utf-8")
    print(f"export: the cell of {sc.name} ({sc.k} arms) as MJCF in {path.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
