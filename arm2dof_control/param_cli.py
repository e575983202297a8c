"""``arm2dof param``: list/get/set/load a node's parameters without ros2cli.

The same services ``ros2 param`` calls (``~/set_parameters`` and friends), for a plain
venv where ros2cli is not installed. Values are parsed like ``ros2 param set`` does
(YAML-ish: ``hnismc``, ``0.5``, ``[60.0, 60.0]``, ``true``). Several ``NAME VALUE`` pairs
are set atomically: all accepted or none.

    arm2dof param set /arm2dof_controller controller hnismc
    arm2dof param set /arm2dof_controller smc.lambda "[60.0, 60.0]" smc.gamma "[8.0, 8.0]"
    arm2dof param get /arm2dof_controller controller nismc.beta
    arm2dof param load /arm2dof_controller config/nismc_b.yaml
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any


def build_parser() -> argparse.ArgumentParser:
    """Options of ``arm2dof param``."""
    p = argparse.ArgumentParser(
        prog="arm2dof param",
        description="List, get, set or load a running node's parameters (no ros2cli needed).",
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        help="seconds to wait for the node's parameter services (default 5)",
    )
    sub = p.add_subparsers(dest="verb", required=True)
    ls = sub.add_parser("list", help="list parameter names")
    ls.add_argument("node")
    get = sub.add_parser("get", help="print parameter values")
    get.add_argument("node")
    get.add_argument("names", nargs="+")
    st = sub.add_parser("set", help="set NAME VALUE pairs (atomically)")
    st.add_argument("node")
    st.add_argument("pairs", nargs="+", metavar="NAME VALUE")
    ld = sub.add_parser("load", help="apply a ROS 2 params file atomically")
    ld.add_argument("node")
    ld.add_argument("file")
    return p


def _value(v: Any) -> str:
    from rclpy.parameter import parameter_value_to_python

    return repr(parameter_value_to_python(v))


def run(args: argparse.Namespace) -> int:
    """Execute one verb against ``args.node``; 0 on success, 1 on a rejected/failed call."""
    import rclpy
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rclpy.parameter import get_parameter_value
    from rclpy.parameter_client import AsyncParameterClient

    node_name = args.node if args.node.startswith("/") else "/" + args.node
    rclpy.init()
    node = rclpy.create_node("arm2dof_param_cli", start_parameter_services=False)
    try:
        client = AsyncParameterClient(node, node_name)
        if not client.wait_for_services(timeout_sec=args.timeout):
            print(
                f"arm2dof param: node {node_name} not found (no parameter services within "
                f"{args.timeout:g} s)",
                file=sys.stderr,
            )
            return 1

        def wait(future: Any) -> Any:
            rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
            if not future.done():
                raise TimeoutError(f"{node_name} did not answer within {args.timeout:g} s")
            return future.result()

        if args.verb == "list":
            for name in sorted(wait(client.list_parameters()).result.names):
                print(name)
            return 0
        if args.verb == "get":
            values = wait(client.get_parameters(args.names)).values
            for name, val in zip(args.names, values, strict=True):
                print(f"{name}: {_value(val)}")
            return 0
        if args.verb == "load":
            results = wait(client.load_parameter_file_atomically(args.file)).result
            results = [results]
        else:
            if len(args.pairs) % 2:
                print("arm2dof param set: give NAME VALUE pairs", file=sys.stderr)
                return 2
            msgs = [
                ParameterMsg(name=n, value=get_parameter_value(v))
                for n, v in zip(args.pairs[::2], args.pairs[1::2], strict=True)
            ]
            if len(msgs) == 1:
                results = wait(client.set_parameters(msgs)).results
            else:
                results = [wait(client.set_parameters_atomically(msgs)).result]
        ok = all(r.successful for r in results)
        for r in results:
            if r.successful:
                print("Set parameter successful")
            else:
                print(f"Setting parameter failed: {r.reason}", file=sys.stderr)
        return 0 if ok else 1
    except TimeoutError as exc:
        print(f"arm2dof param: {exc}", file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def param_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof param``."""
    return run(build_parser().parse_args(argv))
