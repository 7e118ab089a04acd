#!/usr/bin/python3
"""A load of single submits through the balancer, with a replica killed part way (the replica test).

    /usr/bin/python3 replica_load.py --store HOST:PORT --file IN.jsonl --acked OUT.txt
        [--kill-pid PID --kill-after N] [--threads T] [--gen-dir DIR]
    /usr/bin/python3 replica_load.py --verify --store HOST:PORT --acked OUT.txt

Submits every demonstration of IN.jsonl (interchange JSONL, `rtctl synth`) with
SubmitDemonstration from --threads clients at once (default 4), each call with its own
client_request_id. A call that fails with UNAVAILABLE (the balancer could not reach a replica, or
the replica died with the call in flight) is retried with the same client_request_id, so a retry
never stores twice; up to 8 attempts a call, 50 ms doubling to 1 s between them. Any other failure, or UNAVAILABLE past the
last attempt, is an error. After N acknowledged submits it sends SIGKILL to PID (a demostore
replica), so the kill lands in the middle of the load, with the other clients' calls in flight.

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
import threading
import time

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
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
    parser.add_argument("--threads", type=int, default=4)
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

    # Several clients at once, as tablets are: when the kill lands, the others' calls are in
    # flight, some of them on the replica that dies (sent, maybe even committed, never answered).
    lock = threading.Lock()
    state = {"next": 0, "acked": 0, "retries": 0, "errors": 0, "killed": 0}
    out = open(args.acked, "w")

    def say(text):
        with lock:
            print(text, flush=True)

    def worker():
        while True:
            with lock:
                i = state["next"]
                if i >= len(lines):
                    return
                state["next"] += 1
                if args.kill_pid and not state["killed"] and state["acked"] >= args.kill_after:
                    os.kill(args.kill_pid, signal.SIGKILL)
                    state["killed"] = 1
                    print(f"killed pid {args.kill_pid} after {state['acked']} acknowledged "
                          f"submits", flush=True)
            line = lines[i]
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
                    with lock:
                        out.write(f"{request_id} {stored.name}\n")
                        state["acked"] += 1
                    break
                except grpc.RpcError as e:
                    if e.code() == grpc.StatusCode.UNAVAILABLE and attempt < 7:
                        with lock:
                            state["retries"] += 1
                        say(f"retry {request_id} after UNAVAILABLE: {e.details()}")
                        time.sleep(delay)
                        delay = min(delay * 2, 1.0)
                        continue
                    with lock:
                        state["errors"] += 1
                    say(f"error {request_id}: {e.code().name}: {e.details()}")
                    break

    start = time.monotonic()
    threads = [threading.Thread(target=worker) for _ in range(args.threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    out.close()
    acked, retries, errors, killed = (state[k] for k in ("acked", "retries", "errors", "killed"))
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
