#!/usr/bin/python3
"""A load of single submits through the balancer, with a replica killed part way (the replica test).

    /usr/bin/python3 replica_load.py --store HOST:PORT --file IN.jsonl --acked OUT.txt
        [--kill-pid PID --kill-after N] [--gen-dir DIR]
    /usr/bin/python3 replica_load.py --verify --store HOST:PORT --acked OUT.txt

Submits every demonstration of IN.jsonl (interchange JSONL, `rtctl synth`) with
SubmitDemonstration, one call at a time, each with its own client_request_id. A call that fails
with UNAVAILABLE (the balancer could not reach a replica, or the replica died with the call in
flight) is retried with the same client_request_id, so a retry never stores twice; up to 8
attempts a call, 50 ms doubling to 1 s between them. Any other failure, or UNAVAILABLE past the
last attempt, is an error. After N acknowledged submits it sends SIGKILL to PID (a demostore
replica), so the kill lands in the middle of the load.

OUT.txt gets one line per acknowledged submit: "REQUEST_ID NAME". The last line on standard
output is a summary, "acked A retries R errors E killed K seconds S", and the exit status is 0
when E is 0.

With --verify it reads every demonstration OUT.txt names back from --store (a replica, directly)
and checks that it carries its client_request_id; it prints "verified V missing M" and exits 0
when M is 0.
"""
import argparse
import json
import os
import signal
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
import tablet_client  # noqa: E402  (generate_stubs)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--store", required=True)
    parser.add_argument("--file", default="")
    parser.add_argument("--verify", action="store_true")
    parser.add_argument("--acked", required=True)
    parser.add_argument("--kill-pid", type=int, default=0)
    parser.add_argument("--kill-after", type=int, default=0)
    parser.add_argument("--request-prefix", default="replica-load")
    parser.add_argument("--timeout", type=float, default=10.0)
    parser.add_argument("--gen-dir", default="")
    args = parser.parse_args()

    gen_dir = args.gen_dir or tempfile.mkdtemp(prefix="replica-load-stubs.")
    tablet_client.generate_stubs(gen_dir, "protoc", "grpc_python_plugin")
    import grpc
    from robotteam.v1 import common_pb2, demostore_pb2, demostore_pb2_grpc

    if args.verify:
        return verify(args, grpc, demostore_pb2, demostore_pb2_grpc)
    with open(args.file) as f:
        lines = [json.loads(line) for line in f if line.strip()]
    channel = grpc.insecure_channel(args.store)
    store = demostore_pb2_grpc.DemonstrationStoreStub(channel)

    acked = retries = errors = killed = 0
    start = time.monotonic()
    with open(args.acked, "w") as out:
        for i, line in enumerate(lines):
            if args.kill_pid and not killed and acked == args.kill_after:
                os.kill(args.kill_pid, signal.SIGKILL)
                killed = 1
                print(f"killed pid {args.kill_pid} after {acked} acknowledged submits", flush=True)
            request_id = f"{args.request_prefix}-{i}"
            request = demostore_pb2.SubmitDemonstrationRequest(
                demonstration=demostore_pb2.Demonstration(
                    grid=line["grid"], structure_label=line.get("structure_id", ""),
                    demonstrator=line["demonstrator"],
                    source=common_pb2.DemoSource.Value(line["source"]),
                    actions=[common_pb2.Action(**a) for a in line["actions"]]),
                client_request_id=request_id)
            delay = 0.05
            for attempt in range(8):
                try:
                    stored = store.SubmitDemonstration(request, timeout=args.timeout)
                    out.write(f"{request_id} {stored.name}\n")
                    acked += 1
                    break
                except grpc.RpcError as e:
                    if e.code() == grpc.StatusCode.UNAVAILABLE and attempt < 7:
                        retries += 1
                        print(f"retry {request_id} after UNAVAILABLE: {e.details()}", flush=True)
                        time.sleep(delay)
                        delay = min(delay * 2, 1.0)
                        continue
                    errors += 1
                    print(f"error {request_id}: {e.code().name}: {e.details()}", flush=True)
                    break
    seconds = time.monotonic() - start
    print(f"acked {acked} retries {retries} errors {errors} killed {killed} seconds {seconds:.2f}")
    return 0 if errors == 0 else 1


def verify(args, grpc, demostore_pb2, demostore_pb2_grpc):
    store = demostore_pb2_grpc.DemonstrationStoreStub(grpc.insecure_channel(args.store))
    verified = missing = 0
    with open(args.acked) as f:
        for line in f:
            request_id, name = line.split()
            try:
                got = store.GetDemonstration(demostore_pb2.GetDemonstrationRequest(name=name),
                                             timeout=args.timeout)
                if got.client_request_id == request_id:
                    verified += 1
                    continue
                print(f"{name}: client_request_id {got.client_request_id!r}, want {request_id!r}")
            except grpc.RpcError as e:
                print(f"{name} ({request_id}): {e.code().name}: {e.details()}")
            missing += 1
    print(f"verified {verified} missing {missing}")
    return 0 if missing == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
