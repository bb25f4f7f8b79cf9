"""`studio objects list|show|import`: the household object library and user-mesh validation (mm, g)."""

from __future__ import annotations

import argparse

from objects.household import HouseholdObject
from objects.importer import UNITS_TO_MM, import_mesh
from objects.library import get_object, list_objects, object_names
from objects.user import UserLibrary
from studio.cli import add_json_option, emit
from studio.errors import ObjectError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("objects", help="list and show the household objects; check a user mesh")
    osub = p.add_subparsers(dest="objects_command", metavar="ACTION", parser_class=type(p))
    osub.required = True

    lst = osub.add_parser("list", help="every object (library, then yours): name, size, mass, tags and source")
    lst.add_argument("--tag", metavar="TAG", help="only objects with this tag (e.g. light, cylindrical)")
    add_json_option(lst)
    lst.set_defaults(handler=_list)

    show = osub.add_parser("show", help="one object with its mass properties")
    show.add_argument("name", metavar="NAME", help="object name (`studio objects list` shows them)")
    add_json_option(show)
    show.set_defaults(handler=_show)

    imp = osub.add_parser("import", help="import a user mesh (STL, OBJ, PLY, GLB) into your object library",
                          description="Import a mesh as the studio would (units, repairs, mass) and keep it in "
                          "your object library in the data folder, where simulate, plan, compare and optimise "
                          "find it by name. Exit 2 with the reason if the file cannot be used.")
    imp.add_argument("file", metavar="FILE", help="mesh file (.stl, .obj, .ply, .glb)")
    imp.add_argument("--units", default="auto", choices=("auto", *UNITS_TO_MM),
                     help="file units; auto: largest extent < 1 -> m, 1 to 5 -> cm, else mm")
    mass = imp.add_mutually_exclusive_group()
    mass.add_argument("--mass-g", type=float, metavar="G", help="the object's mass in grams")
    mass.add_argument("--density", type=float, metavar="G_PER_CM3", help="density of the solid in g/cm³")
    imp.add_argument("--name", help="object name (default: the file's stem)")
    imp.add_argument("--replace", action="store_true", help="overwrite your object of the same name")
    imp.add_argument("--check", action="store_true", help="only check the file; keep nothing")
    add_json_option(imp)
    imp.set_defaults(handler=_import)

    rm = osub.add_parser("remove", help="remove an imported object from your object library")
    rm.add_argument("name", metavar="NAME", help="name of your imported object")
    add_json_option(rm)
    rm.set_defaults(handler=_remove)


def _size(obj: HouseholdObject) -> str:
    return " x ".join(f"{v:.0f}" for v in obj.size_mm) + " mm"


def _row(obj: HouseholdObject) -> str:
    return f"{obj.name:24s} {_size(obj):20s} {obj.mass_g:7.1f} g  {', '.join(obj.tags)}"


def _list(args: argparse.Namespace) -> int:
    objs = [*list_objects(), *(get_object(n) for n in UserLibrary().names())]
    if args.tag:
        tags = sorted({t for o in objs for t in o.tags})
        objs = [o for o in objs if args.tag in o.tags]
        if not objs:
            raise ObjectError(f"no object has tag {args.tag[:40]!r}; tags in use: {', '.join(tags)}")
    data = [{"name": o.name, "size_mm": [round(v, 2) for v in o.size_mm], "mass_g": o.mass_g,
             "tags": list(o.tags), "source": o.source} for o in objs]
    lines = [f"{'name':24s} {'size (x y z)':20s} {'mass':>9s}  tags"]
    for o in objs:
        lines += [_row(o), f"    source: {o.source}"]
    emit(args, data, "\n".join(lines))
    return 0


def _details(obj: HouseholdObject) -> str:
    d = obj.to_dict()
    inertia = "\n".join("    " + "  ".join(f"{v: .4e}" for v in row) for row in d["inertia_kg_m2"])
    return "\n".join([
        f"{obj.name}: {obj.description}",
        f"  size:      {_size(obj)}",
        f"  mass:      {obj.mass_g:g} g ({obj.mass_model})",
        f"  friction:  {obj.friction_ratio:g}",
        f"  tags:      {', '.join(obj.tags)}",
        f"  volume:    {obj.volume_mm3 / 1e3:.1f} cm³",
        f"  COM:       {', '.join(f'{v:.2f}' for v in obj.center_of_mass_mm)} mm",
        f"  long axis: {obj.long_axis if obj.long_axis is not None else 'none'}",
        "  inertia about the COM (kg·m²):",
        inertia,
        f"  source:    {obj.source}",
    ])


def _show(args: argparse.Namespace) -> int:
    obj = get_object(args.name)
    emit(args, obj.to_dict(), _details(obj))
    return 0


def _import(args: argparse.Namespace) -> int:
    result = import_mesh(args.file, name=args.name, units=args.units, mass_g=args.mass_g,
                         density_g_per_cm3=args.density)
    data: dict = {"object": result.object.to_dict(), "messages": result.messages, "saved": None}
    human = _details(result.object) + "\n" + "\n".join(f"  note: {m}" for m in result.messages)
    if not args.check:
        folder = UserLibrary().add(result.object, reserved=set(object_names()), replace=args.replace)
        data["saved"] = str(folder)
        human += (f"\nadded {result.object.name!r} to your object library ({folder}); use it with "
                  f"--object {result.object.name}")
    emit(args, data, human)
    return 0


def _remove(args: argparse.Namespace) -> int:
    UserLibrary().remove(args.name)
    emit(args, {"removed": args.name}, f"removed {args.name!r} from your object library")
    return 0
