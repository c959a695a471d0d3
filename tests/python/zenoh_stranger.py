"""A stranger on the network of a run over Zenoh, written with another Zenoh implementation
(the `eclipse-zenoh` package from PyPI), holding none of the run's credentials.

Usage: zenoh_stranger.py ENDPOINT KEY_BASE CA_FILE

ENDPOINT is the plant's router (`tls/ADDR:PORT`), KEY_BASE the run's keys (`uav/PREFIX`),
CA_FILE the run's CA certificate (public: a stranger may well have it). Three tries:
- TLS with no certificate at all;
- TLS trusting the run's CA but with no client certificate of its own;
- plain TCP to the same port.
Each try that opens a session subscribes to everything of the run (`KEY_BASE/**`), puts stray
bytes on UAV 3's answer and share keys, and listens for 2 s. One line per try; exit 0 when
no try heard anything (each refused at connection, or heard nothing).
"""

import sys
import threading
import time

import zenoh


def attempt(name, endpoint, base, extra):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", '["%s"]' % endpoint)
    conf.insert_json5("connect/timeout_ms", "3000")
    for k, v in extra.items():
        conf.insert_json5(k, v)
    try:
        session = zenoh.open(conf)
    except Exception as e:  # the router refused the link: what is expected
        print("%s: refused at connection (%s)" % (name, str(e).splitlines()[0][:120]))
        return 0
    heard = [0]
    lock = threading.Lock()

    def on_sample(_sample):
        with lock:
            heard[0] += 1

    sub = session.declare_subscriber(base + "/**", on_sample)
    for what in ("answer", "share"):
        for _ in range(100):
            session.put("%s/%s/3" % (base, what), b"\xff\x00\x01")
    time.sleep(2.0)
    sub.undeclare()
    session.close()
    print("%s: connected; heard %d messages of the run" % (name, heard[0]))
    return heard[0]


def main():
    endpoint, base, ca = sys.argv[1:4]
    addr = endpoint.split("/", 1)[1]
    total = 0
    total += attempt("tls, no certificate", "tls/" + addr, base, {})
    total += attempt(
        "tls, the run's CA, no client certificate",
        "tls/" + addr,
        base,
        {"transport/link/tls/root_ca_certificate": '"%s"' % ca},
    )
    total += attempt("plain tcp", "tcp/" + addr, base, {})
    print("stranger heard %d messages in all" % total)
    sys.exit(0 if total == 0 else 1)


if __name__ == "__main__":
    main()
