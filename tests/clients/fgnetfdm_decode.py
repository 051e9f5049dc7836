#!/usr/bin/env python3
"""Independent decoder of xflex's FlightGear FGNetFDM v24 output (408 bytes, big-endian).

Listens on UDP, decodes each packet with `struct` from the field list of FlightGear's
net_fdm.hxx (v24), and prints one JSON line per packet (or a summary with --count N).

    python3 tests/clients/fgnetfdm_decode.py --port 5550 --count 10
"""
import argparse
import json
import math
import socket
import struct
import sys

# Field list of FGNetFDM v24 (net_fdm.hxx), FG_MAX_ENGINES=4, FG_MAX_WHEELS=3, FG_MAX_TANKS=4.
FIELDS = [
    ("version", "I"), ("padding", "I"),
    ("longitude", "d"), ("latitude", "d"), ("altitude", "d"),
    ("agl", "f"), ("phi", "f"), ("theta", "f"), ("psi", "f"), ("alpha", "f"), ("beta", "f"),
    ("phidot", "f"), ("thetadot", "f"), ("psidot", "f"), ("vcas", "f"), ("climb_rate", "f"),
    ("v_north", "f"), ("v_east", "f"), ("v_down", "f"),
    ("v_body_u", "f"), ("v_body_v", "f"), ("v_body_w", "f"),
    ("A_X_pilot", "f"), ("A_Y_pilot", "f"), ("A_Z_pilot", "f"),
    ("stall_warning", "f"), ("slip_deg", "f"),
    ("num_engines", "I"), ("eng_state", "4I"), ("rpm", "4f"), ("fuel_flow", "4f"),
    ("fuel_px", "4f"), ("egt", "4f"), ("cht", "4f"), ("mp_osi", "4f"), ("tit", "4f"),
    ("oil_temp", "4f"), ("oil_px", "4f"),
    ("num_tanks", "I"), ("fuel_quantity", "4f"),
    ("num_wheels", "I"), ("wow", "3I"), ("gear_pos", "3f"), ("gear_steer", "3f"),
    ("gear_compression", "3f"),
    ("cur_time", "I"), ("warp", "i"), ("visibility", "f"),
    ("elevator", "f"), ("elevator_trim_tab", "f"), ("left_flap", "f"), ("right_flap", "f"),
    ("left_aileron", "f"), ("right_aileron", "f"), ("rudder", "f"), ("nose_wheel", "f"),
    ("speedbrake", "f"), ("spoilers", "f"),
]
FMT = ">" + "".join(f for _, f in FIELDS)
SIZE = struct.calcsize(FMT)
assert SIZE == 408, SIZE


def decode(data: bytes) -> dict:
    if len(data) != SIZE:
        raise ValueError(f"packet is {len(data)} bytes, FGNetFDM v24 is {SIZE}")
    vals = list(struct.unpack(FMT, data))
    out = {}
    for name, f in FIELDS:
        n = int(f[:-1]) if len(f) > 1 else 1
        out[name] = vals[:n] if n > 1 else vals[0]
        del vals[:n]
    if out["version"] != 24:
        raise ValueError(f"version {out['version']}, expected 24")
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bind", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=5550)
    ap.add_argument("--count", type=int, default=0, help="stop after N packets and print a summary")
    ap.add_argument("--timeout", type=float, default=10.0)
    a = ap.parse_args()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((a.bind, a.port))
    s.settimeout(a.timeout)
    # One line on stderr once bound: the test waits for it instead of sleeping.
    print(f"fgnetfdm_decode: listening {a.bind}:{a.port}", file=sys.stderr, flush=True)
    got = []
    try:
        while a.count == 0 or len(got) < a.count:
            data, _ = s.recvfrom(2048)
            d = decode(data)
            rec = {
                "lat_deg": math.degrees(d["latitude"]), "lon_deg": math.degrees(d["longitude"]),
                "alt_m": d["altitude"], "phi_deg": math.degrees(d["phi"]),
                "theta_deg": math.degrees(d["theta"]), "psi_deg": math.degrees(d["psi"]),
                "vcas_kt": d["vcas"], "elevator": d["elevator"],
            }
            got.append(rec)
            if a.count == 0:
                print(json.dumps(rec), flush=True)
    except socket.timeout:
        pass
    if a.count:
        ok = bool(got) and all(-90 <= g["lat_deg"] <= 90 and -180 <= g["lon_deg"] <= 180 for g in got)
        print(json.dumps({"packets": len(got), "sane": ok, "last": got[-1] if got else None}))
        return 0 if ok and len(got) == a.count else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
