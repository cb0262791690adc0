#!/usr/bin/python3
"""Runs plan_client.py against a real planner service: `palletdock serve` with a planner
node whose plan endpoint is tcp with CURVE, and checks the replies.

usage: test_plan_client.py PALLETDOCK_BINARY PROTO_PY_DIR SOURCE_DIR
"""
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

import plan_client


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check(condition, what):
    if not condition:
        raise AssertionError(what)
    print("ok:", what)


def main(binary, proto_dir, source_dir):
    pb = plan_client.load_messages(proto_dir)
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("service", "client"):
            subprocess.run([binary, "keygen", "--out", os.path.join(tmp, name)], check=True, stdout=subprocess.DEVNULL)
        endpoint = f"tcp://127.0.0.1:{free_port()}"
        config = {
            "scenario": os.path.join(source_dir, "scenarios", "default.json"),
            "security": {"key": "service", "admitted": ["client.pub"]},
            "streams": {"beliefs": f"tcp://127.0.0.1:{free_port()}", "commands": f"tcp://127.0.0.1:{free_port()}",
                        "plan_service": endpoint},
            "nodes": {"planner": {"policy": "optimised"}},
        }
        with open(os.path.join(tmp, "planner.json"), "w") as f:
            json.dump(config, f)
        log = open(os.path.join(tmp, "serve.log"), "w+")
        serve = subprocess.Popen([binary, "serve", "--config", os.path.join(tmp, "planner.json")], stdout=log,
                                 stderr=subprocess.STDOUT)
        try:
            server_public = plan_client.read_key(os.path.join(tmp, "service.pub"))
            client_secret = plan_client.read_key(os.path.join(tmp, "client.key"))
            # The Lazy Pirate retries cover the service's start-up.
            client = plan_client.PlanClient(endpoint, server_public, client_secret, timeout_ms=2000, attempts=15)

            plan = client.request(pb, plan_client.make_request(pb, (3.0, 0.05, 0.1), (0.05, 0.05, 0.05), 7))
            check(plan is not None, "the planner service answers a plan request")
            print(plan_client.describe(pb, plan))
            check(plan.request_id == 7, "the reply echoes the request id")
            check(plan.error_code == pb.ERROR_CODE_OK, "the request is accepted (ERROR_CODE_OK)")
            check(plan.decision in (pb.DECISION_MEASURE, pb.DECISION_DOCK, pb.DECISION_BACK_UP),
                  "the decision moves the vehicle from 3 m away")
            check(0.0 <= plan.p_fail <= 1.0 and plan.policy == "optimised", "a predicted P_fail from the optimised policy")
            check(len(plan.postures) == 1 and plan.postures[0].frames >= 1, "the next posture with its frames")

            again = client.request(pb, plan_client.make_request(pb, (3.0, 0.05, 0.1), (0.05, 0.05, 0.05), 7))
            check(again == plan, "a retry with the same request id gets the same reply (reply cache)")

            bad = plan_client.make_request(pb, (float("nan"), 0.05, 0.1), (0.05, 0.05, 0.05), 8)
            reply = client.request(pb, bad)
            check(reply is not None and reply.error_code == pb.ERROR_CODE_INVALID_ARGUMENT,
                  "a NaN pose is answered with ERROR_CODE_INVALID_ARGUMENT")
            check("plan_request.belief.components[0].mean.x_m" in reply.error_message and "nan" in reply.error_message,
                  f"the error names the field and the value: {reply.error_message}")

            garbage = client.request_bytes(b"\xff\x00garbage", None)
            check(garbage is not None and pb.Envelope.FromString(garbage).plan.error_code == pb.ERROR_CODE_MALFORMED,
                  "garbage bytes are answered with ERROR_CODE_MALFORMED")

            main_code = plan_client.main(["--endpoint", endpoint, "--server-key", os.path.join(tmp, "service.pub"),
                                          "--client-key", os.path.join(tmp, "client"), "--proto-dir", proto_dir,
                                          "--request-id", "9", "--pose", "2.5", "-0.05", "-0.08"])
            check(main_code == 0, "the command line client exits 0 on a plan")
        finally:
            serve.send_signal(signal.SIGTERM)
            try:
                code = serve.wait(timeout=10)
            except subprocess.TimeoutExpired:
                serve.kill()
                code = None
            log.seek(0)
            text = log.read()
        if code != 0:
            print(text)
        check(code == 0, "palletdock serve exits cleanly on SIGTERM")


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    main(*sys.argv[1:4])
