"""Reference peer: generate Python with the real lcm-gen and report fingerprints / encodings.

    python lcm_gen_python.py fingerprints OUTDIR FILE.lcm...
        prints `package.type 0x<16 hex>` for every struct lcm-gen generated.
    python lcm_gen_python.py encode OUTDIR TYPE JSON
        builds the message from JSON (nested dicts / lists) and prints its encoding as hex.
    python lcm_gen_python.py decode OUTDIR TYPE HEX
        decodes and prints the message as JSON.
    python lcm_gen_python.py batch OUTDIR
        reads lines `{"type": T, "value": V, "hex": H}` on stdin; for each prints a line
        `{"hex": <Python's encoding of V>, "decoded": <Python's decoding of H as JSON>}`.
    python lcm_gen_python.py sub OUTDIR CHANNEL N
        subscribes on the default LCM URL, prints READY, then one JSON line per message
        (`{"channel", "type", "msg"}`, decoded by fingerprint) until N messages arrived.
    python lcm_gen_python.py pub OUTDIR CHANNEL
        reads lines `{"type": T, "value": V}` on stdin and publishes each on CHANNEL.

Run only inside a private network namespace (tools/netns-run): it imports the lcm module.
"""
import importlib
import json
import os
import subprocess
import sys


def generate(outdir, files):
    lcm_gen = os.path.join(os.path.dirname(sys.executable), "lcm-gen")
    subprocess.run([lcm_gen, "--python", "--ppath", outdir] + files, check=True, stdout=subprocess.DEVNULL)


def load(outdir, full):
    sys.path.insert(0, outdir)
    pkg, _, short = full.rpartition(".")
    mod = importlib.import_module(f"{pkg}.{short}" if pkg else short)
    return getattr(mod, short)


def build(cls, value):
    """Fill an lcm-gen Python object from JSON using the class's own slot/type tables."""
    obj = cls()
    for name, typ, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if name not in value:
            continue
        setattr(obj, name, convert(typ, dims, value[name], cls.__module__))
    return obj


def convert(typ, dims, v, module):
    if dims:
        return [convert(typ, dims[1:], x, module) for x in v]
    if typ in ("int8_t", "int16_t", "int32_t", "int64_t"):
        return int(v)
    if typ in ("float", "double"):
        return float(v)
    if typ == "boolean":
        return bool(v)
    if typ == "byte":
        return int(v)
    if typ == "string":
        return v
    pkg = module.rpartition(".")[0]
    full = typ if "." in typ else (f"{pkg}.{typ}" if pkg else typ)
    p, _, s = full.rpartition(".")
    return build(getattr(importlib.import_module(f"{p}.{s}" if p else s), s), v)


def to_json(obj):
    if hasattr(obj, "__slots__"):
        return {k: to_json(getattr(obj, k)) for k in obj.__slots__}
    if isinstance(obj, (list, tuple)):
        return [to_json(x) for x in obj]
    if isinstance(obj, bytes):
        return list(obj)
    return obj


def all_types(outdir):
    sys.path.insert(0, outdir)
    found = {}
    for root, _, names in sorted(os.walk(outdir)):
        for n in sorted(names):
            if not n.endswith(".py") or n == "__init__.py":
                continue
            rel = os.path.relpath(os.path.join(root, n[:-3]), outdir).replace(os.sep, ".")
            cls = getattr(importlib.import_module(rel), rel.rpartition(".")[2], None)
            if cls is not None and hasattr(cls, "_get_packed_fingerprint"):
                found[cls._get_packed_fingerprint()] = (rel, cls)
    return found


def main():
    cmd, outdir = sys.argv[1], sys.argv[2]
    if cmd == "fingerprints":
        files = sys.argv[3:]
        generate(outdir, files)
        sys.path.insert(0, outdir)
        for root, _, names in sorted(os.walk(outdir)):
            for n in sorted(names):
                if not n.endswith(".py") or n == "__init__.py":
                    continue
                rel = os.path.relpath(os.path.join(root, n[:-3]), outdir).replace(os.sep, ".")
                short = rel.rpartition(".")[2]
                cls = getattr(importlib.import_module(rel), short, None)
                if cls is not None and hasattr(cls, "_get_packed_fingerprint"):
                    fp = int.from_bytes(cls._get_packed_fingerprint(), "big")
                    print(f"{rel} 0x{fp:016x}")
    elif cmd == "encode":
        cls = load(outdir, sys.argv[3])
        obj = build(cls, json.loads(sys.argv[4]))
        print(obj.encode().hex())
    elif cmd == "decode":
        cls = load(outdir, sys.argv[3])
        print(json.dumps(to_json(cls.decode(bytes.fromhex(sys.argv[4])))))
    elif cmd == "batch":
        for line in sys.stdin:
            req = json.loads(line)
            cls = load(outdir, req["type"])
            out = {"hex": build(cls, req["value"]).encode().hex()}
            out["decoded"] = to_json(cls.decode(bytes.fromhex(req["hex"])))
            print(json.dumps(out), flush=True)
    elif cmd == "sub":
        import lcm

        channel, n = sys.argv[3], int(sys.argv[4])
        types = all_types(outdir)
        lc = lcm.LCM()
        got = []

        def handle(ch, data):
            name, cls = types.get(data[:8], (None, None))
            msg = to_json(cls.decode(data)) if cls else None
            got.append(1)
            print(json.dumps({"channel": ch, "type": name, "size": len(data), "msg": msg}), flush=True)

        lc.subscribe(channel, handle)
        print("READY", flush=True)
        while len(got) < n:
            lc.handle_timeout(10000) or sys.exit("timed out waiting for messages")
    elif cmd == "pub":
        import lcm

        channel = sys.argv[3]
        lc = lcm.LCM()
        for line in sys.stdin:
            req = json.loads(line)
            lc.publish(channel, build(load(outdir, req["type"]), req["value"]).encode())
            print("SENT", flush=True)
    else:
        sys.exit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
