#!/usr/bin/env python3
"""Sorts the ThreadSanitizer reports of one test binary's output into known classes.

Usage: tsan_triage.py LOG   (scripts/sanitize-all.sh tsan runs it on each binary's output)

Debian's gRPC is not built with -fsanitize=thread, so the happens-before edges inside it (a
server's Shutdown waiting for its handler threads, a completion queue handing a finished call
to the caller) are invisible to TSan, and two kinds of report follow from them whatever our
code does. They are counted, not suppressed by name:

  shutdown:  a service object (or its vtable) freed after its server has shut down, racing
             with the last accesses of a handler thread gRPC has already finished;
  handover:  data gRPC's threads wrote into a call (status, message, metadata) read by the
             caller through grpcpp's inline call-op code.

Every other report is printed in full, and the exit status is 1 when there is one.
docs/reliability.md ("Sanitizers") has the figures of a run.
"""
import re
import sys


def classify(report: str) -> str:
    kind = report.split(' (pid')[0]
    # The accesses' stacks: everything before the thread, location and mutex sections.
    accesses = re.split(r'\n  (?:Thread T|Location is|Mutex M)', report)[0]
    if kind.startswith('data race'):
        if re.search(r'~\w+Service\(\)|~(Store|Trainer|Predictor|Gateway)Server\(\)', accesses):
            return 'shutdown'
        if re.search(r'grpc::internal::CallOp|grpc::CompletionQueue::|grpc::internal::Interceptor',
                     accesses):
            return 'handover'
    return 'other'


def main() -> int:
    text = open(sys.argv[1], errors='replace').read()
    reports = [r.split('SUMMARY:')[0] for r in text.split('WARNING: ThreadSanitizer: ')[1:]]
    counts = {'shutdown': 0, 'handover': 0, 'other': 0}
    for r in reports:
        cls = classify(r)
        counts[cls] += 1
        if cls == 'other':
            print('WARNING: ThreadSanitizer: ' + r)
    print(f"tsan_triage: {len(reports)} reports: {counts['shutdown']} shutdown, "
          f"{counts['handover']} handover, {counts['other']} other")
    return 1 if counts['other'] else 0


if __name__ == '__main__':
    sys.exit(main())
