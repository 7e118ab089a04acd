#!/usr/bin/python3
"""A tablet-style Python client of the demonstration store, on stubs generated from the protos.

    /usr/bin/python3 tablet_client.py --store HOST:PORT [--token TOKEN] [--gen-dir DIR]

It acts as the AR tablet does after a person has built a structure in manual mode: it checks the
store's health, reads the workspace, submits the demonstration (source AR_TABLET, with a client
request id so that a retry is harmless) and reads it back. Along the way it checks what a tablet
relies on: the stored demonstration equals what was sent, a retry with the same request id
returns the first result and stores nothing, the demonstration is listed under its person, an
invalid sequence is refused with INVALID_ARGUMENT naming the step, and (with --token) a call
without a token is refused with UNAUTHENTICATED.

The stubs are generated at run time into --gen-dir (a temporary folder by default) with protoc and
Debian's grpc_python_plugin; nothing generated is kept in the repository. It needs Debian's
python3-grpcio and python3-protobuf, so run it with /usr/bin/python3 (a pyenv or venv python
does not see Debian's modules). Exit status: 0 when every check passed, 1 otherwise.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import uuid

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO_ROOT = os.path.normpath(os.path.join(HERE, "..", "..", "proto"))
PROTOS = [
    "robotteam/v1/common.proto",
    "robotteam/v1/model.proto",
    "robotteam/v1/demostore.proto",
]


def generate_stubs(out_dir, protoc, plugin):
    """Runs protoc with the Python and gRPC Python generators; out_dir goes on sys.path."""
    for tool in (protoc, plugin):
        if not shutil.which(tool):
            sys.exit(f"tablet_client: {tool} not found (Debian packages protobuf-compiler and "
                     f"protobuf-compiler-grpc)")
    os.makedirs(out_dir, exist_ok=True)
    # The health proto's own path would generate the Python package grpc.health.v1, which the
    # installed grpc package (a regular package) hides. Compile a copy under another path: the
    # proto package, and so the service name on the wire, stays grpc.health.v1.
    health_dir = os.path.join(out_dir, "proto", "rt_health", "v1")
    os.makedirs(health_dir, exist_ok=True)
    shutil.copy(os.path.join(PROTO_ROOT, "grpc", "health", "v1", "health.proto"), health_dir)
    command = [
        shutil.which(protoc),
        f"--proto_path={PROTO_ROOT}",
        f"--proto_path={os.path.join(out_dir, 'proto')}",
        "--proto_path=/usr/include",  # google/protobuf/*.proto (libprotobuf-dev)
        f"--python_out={out_dir}",
        f"--grpc_out={out_dir}",
        f"--plugin=protoc-gen-grpc={shutil.which(plugin)}",
    ] + PROTOS + ["rt_health/v1/health.proto"]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        sys.exit(f"tablet_client: protoc failed:\n{result.stderr}")
    sys.path.insert(0, out_dir)


class Checks:
    def __init__(self):
        self.passed = 0
        self.failed = 0

    def ok(self, what):
        self.passed += 1
        print(f"  ok    {what}")

    def fail(self, what):
        self.failed += 1
        print(f"  FAIL  {what}")

    def expect(self, condition, what, detail=""):
        if condition:
            self.ok(what)
        else:
            self.fail(f"{what}{': ' + detail if detail else ''}")
        return condition


def run(args):
    import grpc  # noqa: E402  (Debian's python3-grpcio)
    from google.protobuf import json_format
    from rt_health.v1 import health_pb2, health_pb2_grpc  # grpc.health.v1, see above
    from robotteam.v1 import common_pb2, demostore_pb2, demostore_pb2_grpc

    checks = Checks()
    metadata = [("authorization", f"Bearer {args.token}")] if args.token else []
    timeout = args.timeout
    channel = grpc.insecure_channel(args.store)
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    except grpc.FutureTimeoutError:
        checks.fail(f"connect to {args.store} within {timeout} s")
        return checks
    store = demostore_pb2_grpc.DemonstrationStoreStub(channel)
    health = health_pb2_grpc.HealthStub(channel)
    print(f"== tablet client against {args.store} (grpcio {grpc.__version__})")

    # Health needs no token.
    for service in ("", "robotteam.v1.DemonstrationStore"):
        response = health.Check(health_pb2.HealthCheckRequest(service=service), timeout=timeout)
        checks.expect(response.status == health_pb2.HealthCheckResponse.SERVING,
                      f"health {service or '(server)'} is SERVING",
                      health_pb2.HealthCheckResponse.ServingStatus.Name(response.status))

    if args.token:
        try:
            store.GetWorkspace(demostore_pb2.GetWorkspaceRequest(name="workspaces/default"),
                               timeout=timeout)
            checks.fail("GetWorkspace without a token succeeded; want UNAUTHENTICATED")
        except grpc.RpcError as e:
            checks.expect(e.code() == grpc.StatusCode.UNAUTHENTICATED,
                          "a call without a token is refused with UNAUTHENTICATED",
                          f"{e.code().name}: {e.details()}")

    workspace = store.GetWorkspace(demostore_pb2.GetWorkspaceRequest(name="workspaces/default"),
                                   metadata=metadata, timeout=timeout)
    spec = workspace.spec
    types = [t.name for t in spec.block_types]
    checks.expect(spec.levels >= 2 and spec.rows >= 1 and spec.cols >= 3 and len(types) >= 2,
                  f"workspace {workspace.name}: {spec.levels} levels of {spec.rows} x {spec.cols}, "
                  f"blocks {', '.join(types)}")

    # What the person built on the tablet: three blocks on level 0 of row 0 (the first type), and
    # one of the second type on top of the middle one; placed left, right, middle, then on top.
    first, second = spec.block_types[0], spec.block_types[1]
    empty_row = "." * spec.cols
    rows0 = [first.symbol * 3 + "." * (spec.cols - 3)] + [empty_row] * (spec.rows - 1)
    rows1 = ["." + second.symbol + "." * (spec.cols - 2)] + [empty_row] * (spec.rows - 1)
    grid = "/".join(rows0) + "|" + "/".join(rows1)
    person = f"tablet-{uuid.uuid4().hex[:8]}"
    actions = [
        common_pb2.Action(level=0, row=0, col=0, block=first.name),
        common_pb2.Action(level=0, row=0, col=2, block=first.name),
        common_pb2.Action(level=0, row=0, col=1, block=first.name),
        common_pb2.Action(level=1, row=0, col=1, block=second.name),
    ]
    request_id = f"tablet-session-{uuid.uuid4()}"
    request = demostore_pb2.SubmitDemonstrationRequest(
        demonstration=demostore_pb2.Demonstration(
            workspace="workspaces/default", grid=grid, demonstrator=person,
            source=common_pb2.AR_TABLET, actions=actions),
        client_request_id=request_id)

    stored = store.SubmitDemonstration(request, metadata=metadata, timeout=timeout)
    checks.expect(stored.name.startswith("demonstrations/"),
                  f"SubmitDemonstration stored {stored.name} (structure {stored.structure})")

    # A retry (say the tablet lost the answer on Wi-Fi) returns the first result.
    again = store.SubmitDemonstration(request, metadata=metadata, timeout=timeout)
    checks.expect(again.name == stored.name,
                  "a retry with the same client_request_id returns the same demonstration",
                  f"{again.name} != {stored.name}")

    # Read it back.
    read = store.GetDemonstration(demostore_pb2.GetDemonstrationRequest(name=stored.name),
                                  metadata=metadata, timeout=timeout)
    checks.expect(list(read.actions) == actions, "GetDemonstration returns the actions in order",
                  json_format.MessageToJson(read))
    checks.expect(read.grid == grid, f"the stored grid is {read.grid!r}", f"want {grid!r}")
    checks.expect(read.demonstrator == person and read.source == common_pb2.AR_TABLET,
                  f"demonstrator {read.demonstrator}, source "
                  f"{common_pb2.DemoSource.Name(read.source)}")
    checks.expect(read.client_request_id == request_id, "the client_request_id is kept")
    checks.expect(read.create_time.seconds > 0,
                  f"create_time {read.create_time.ToJsonString()}")
    print("  demonstration as proto3 JSON: " +
          json_format.MessageToJson(read, indent=None, preserving_proto_field_name=True))

    # Listed under the person, exactly once despite the retry.
    listing = store.ListDemonstrations(
        demostore_pb2.ListDemonstrationsRequest(
            filter=common_pb2.DemonstrationFilter(demonstrators=[person])),
        metadata=metadata, timeout=timeout)
    names = [d.name for d in listing.demonstrations]
    checks.expect(names == [stored.name], f"ListDemonstrations for {person}: {names}")

    structure = store.GetStructure(demostore_pb2.GetStructureRequest(name=stored.structure),
                                   metadata=metadata, timeout=timeout)
    checks.expect(structure.grid == grid and structure.block_count == len(actions),
                  f"GetStructure {structure.name}: {structure.block_count} blocks")

    # The block on top before the one beneath it: refused, the step named, nothing stored.
    bad = demostore_pb2.SubmitDemonstrationRequest(
        demonstration=demostore_pb2.Demonstration(
            workspace="workspaces/default", grid=grid, demonstrator=person,
            source=common_pb2.AR_TABLET,
            actions=[actions[0], actions[1], actions[3], actions[2]]))
    try:
        store.SubmitDemonstration(bad, metadata=metadata, timeout=timeout)
        checks.fail("an unsupported placement was accepted")
    except grpc.RpcError as e:
        checks.expect(e.code() == grpc.StatusCode.INVALID_ARGUMENT and "step 3" in e.details(),
                      f"an unsupported placement is refused: {e.code().name}: {e.details()}")
    listing = store.ListDemonstrations(
        demostore_pb2.ListDemonstrationsRequest(
            filter=common_pb2.DemonstrationFilter(demonstrators=[person])),
        metadata=metadata, timeout=timeout)
    checks.expect(len(listing.demonstrations) == 1, "the refused one was not stored")
    channel.close()
    return checks


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--store", required=True, help="demostore address HOST:PORT")
    parser.add_argument("--token", default=os.environ.get("ROBOTTEAM_TOKEN", ""),
                        help="bearer token (demonstrator role is enough); default $ROBOTTEAM_TOKEN")
    parser.add_argument("--gen-dir", help="where to generate the stubs (default: a temporary folder)")
    parser.add_argument("--timeout", type=float, default=10, help="deadline of each call, seconds")
    parser.add_argument("--protoc", default="protoc")
    parser.add_argument("--grpc-python-plugin", default="grpc_python_plugin")
    args = parser.parse_args()

    try:
        import grpc  # noqa: F401
        import google.protobuf  # noqa: F401
    except ImportError as e:
        sys.exit(f"tablet_client: {e}: install Debian's python3-grpcio and python3-protobuf and "
                 f"run with /usr/bin/python3 (this is {sys.executable})")

    temporary = None
    gen_dir = args.gen_dir
    if not gen_dir:
        temporary = tempfile.mkdtemp(prefix="robotteam-pystubs-")
        gen_dir = temporary
    try:
        generate_stubs(gen_dir, args.protoc, args.grpc_python_plugin)
        try:
            checks = run(args)
        except Exception as e:  # an unexpected RPC error or a bug: report it as a failure
            import traceback
            traceback.print_exc()
            print(f"  FAIL  {type(e).__name__}: {e}")
            checks = Checks()
            checks.failed = 1
    finally:
        if temporary:
            shutil.rmtree(temporary, ignore_errors=True)
    print(f"{checks.passed} passed, {checks.failed} failed")
    return 0 if checks.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
