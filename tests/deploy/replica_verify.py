#!/usr/bin/python3
"""Reads back what the replica test's load acknowledged (tests/deploy/replicas_test.sh).

    /usr/bin/python3 replica_verify.py --store HOST:PORT --acked ACKED.txt [--gen-dir DIR]

ACKED.txt is replica_load's list of acknowledged submits, one "REQUEST_ID NAME" a line. Reads
every demonstration it names from --store (a replica, directly) with GetDemonstration and checks
that it carries its client_request_id; prints "verified V missing M" and exits 0 when M is 0.
"""
import argparse
import os
import sys
import tempfile

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
import tablet_client  # noqa: E402  (generate_stubs)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--store", required=True)
    parser.add_argument("--acked", required=True)
    parser.add_argument("--timeout", type=float, default=10.0)
    parser.add_argument("--gen-dir", default="")
    args = parser.parse_args()

    gen_dir = args.gen_dir or tempfile.mkdtemp(prefix="replica-verify-stubs.")
    tablet_client.generate_stubs(gen_dir, "protoc", "grpc_python_plugin")
    import grpc
    from robotteam.v1 import demostore_pb2, demostore_pb2_grpc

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
