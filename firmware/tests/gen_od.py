"""Generate firmware/gard.eds and firmware/src/device_od_table.h from one table.

The object dictionary of the GARD controller (docs/device-od.md). Run from the
repo root:  python firmware/tests/gen_od.py
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
U8, U16, U32, I32, R32, VSTR, DOMAIN = 0x5, 0x6, 0x7, 0x4, 0x8, 0x9, 0xF
TNAME = {U8: "U8", U16: "U16", U32: "U32", I32: "I32", R32: "R32", VSTR: "VSTR", DOMAIN: "DOMAIN"}

# (index, sub, name, type, access, default, low, high); access ro rw wo rwc
# sub None = a VAR object.
E = []


def var(idx, name, t, acc, default=None, low=None, high=None):
    E.append((idx, None, name, t, acc, default, low, high))


def rec(idx, name, subs, array=False):
    E.append((idx, "REC", name, array, len(subs), None, None, None))
    for s, (n, t, acc, *rest) in enumerate(subs, start=1):
        if n is None:
            continue
        d = rest[0] if rest else None
        lo = rest[1] if len(rest) > 1 else None
        hi = rest[2] if len(rest) > 2 else None
        E.append((idx, s, n, t, acc, d, lo, hi))


var(0x1000, "Device type", U32, "ro", 0)
var(0x1001, "Error register", U8, "ro", 0)
E.append((0x1003, "REC", "Pre-defined error field", True, 8, None, None, None))
E.append((0x1003, 0, "Number of errors", U8, "rw", 0, 0, 8))
for i in range(1, 9):
    E.append((0x1003, i, f"Standard error field {i}", U32, "ro", 0, None, None))
var(0x1008, "Manufacturer device name", VSTR, "ro", "GARD controller")
var(0x1009, "Manufacturer hardware version", VSTR, "ro", "emulated")
var(0x100A, "Manufacturer software version", VSTR, "ro", "gard-fw 0.1")
var(0x1014, "COB-ID EMCY", U32, "ro", 0x90)
# the PC's heartbeat: bits 16..23 its node id, 0..15 the time in ms; 0 = off
rec(0x1016, "Consumer heartbeat time", [("Consumer heartbeat time 1", U32, "rw", 0)], array=True)
var(0x1017, "Producer heartbeat time", U16, "rw", 100, 0, 60000)
rec(0x1018, "Identity object", [("Vendor-ID", U32, "ro", 0), ("Product code", U32, "ro", 0x47415244),
                                 ("Revision number", U32, "ro", 0x00010000), ("Serial number", U32, "ro", 1)])
rec(0x1200, "SDO server parameter", [("COB-ID client to server", U32, "ro", 0x610),
                                      ("COB-ID server to client", U32, "ro", 0x590)])
for k, cob in enumerate((0x210, 0x310)):
    rec(0x1400 + k, f"RPDO{k+1} communication parameter",
        [("COB-ID used by RPDO", U32, "ro", cob), ("Transmission type", U8, "ro", 0xFF)])
RPDO_MAP = [[0x24000120, 0x24000220], [0x24010120, 0x24010220]]
for k, m in enumerate(RPDO_MAP):
    E.append((0x1600 + k, "REC", f"RPDO{k+1} mapping parameter", False, len(m), None, None, None))
    E.append((0x1600 + k, 0, "Number of mapped objects", U8, "ro", len(m), None, None))
    for s, v in enumerate(m, start=1):
        E.append((0x1600 + k, s, f"Mapped object {s}", U32, "ro", v, None, None))
# TPDO5 (target velocity) has no slot in the predefined connection set; 0x1A0
# (node 0x20's TPDO1 there) is free on a GARD bus (drives 1, 2, controller 0x10).
for k, cob in enumerate((0x190, 0x290, 0x390, 0x490, 0x1A0)):
    rec(0x1800 + k, f"TPDO{k+1} communication parameter",
        [("COB-ID used by TPDO", U32, "ro", cob), ("Transmission type", U8, "ro", 0xFE),
         ("Inhibit time", U16, "ro", 0), None and None or (None, None, None),
         ("Event timer", U16, "rw", 10, 0, 1000)])
TPDO_MAP = [[0x25000120, 0x25000220], [0x25010120, 0x25010220], [0x25020120, 0x25020220],
            [0x20000108, 0x20000408, 0x20000208, 0x25030008, 0x20000320], [0x25040120, 0x25040220]]
for k, m in enumerate(TPDO_MAP):
    E.append((0x1A00 + k, "REC", f"TPDO{k+1} mapping parameter", False, len(m), None, None, None))
    E.append((0x1A00 + k, 0, "Number of mapped objects", U8, "ro", len(m), None, None))
    for s, v in enumerate(m, start=1):
        E.append((0x1A00 + k, s, f"Mapped object {s}", U32, "ro", v, None, None))

rec(0x2000, "Device status", [("State", U8, "ro", 0), ("First fault", U8, "ro", 0), ("Fault mask", U32, "ro", 0),
                              ("Mode", U8, "ro", 0), ("Homed", U8, "ro", 0), ("Motion flags", U32, "ro", 0),
                              ("Last command result", I32, "ro", 0)])
rec(0x2001, "Platform", [("Reset cause", U8, "ro", 0), ("Brown-out level", U8, "ro", 0xFF),
                         ("Read-out protection", U8, "ro", 0xFF)])
rec(0x2002, "Tick timing", [("Ticks", U32, "ro", 0), ("Last duration us", U32, "ro", 0),
                            ("Max duration us", U32, "rw", 0, 0, 0), ("Max gap us", U32, "rw", 0, 0, 0)])
var(0x2010, "Command", U8, "wo", 0, 1, 5)
var(0x2011, "Mode select", U8, "rw", 0, 0, 5)
rec(0x2012, "Move to", [("Target x", R32, "rw", 0.0), ("Target y", R32, "rw", 0.0),
                        ("Speed", R32, "rw", 20.0), ("Go", U8, "wo", 0, 1, 1)])
rec(0x2100, "Mode parameters", [
    ("Path speed", R32, "rw", 20.0), ("Path direction x", R32, "rw", 1.0), ("Path direction y", R32, "rw", 0.0),
    ("Path centerline", U8, "rw", 1, 0, 1), ("Mass", R32, "rw", 10.0), ("Damping", R32, "rw", 0.0),
    ("Friction mu", R32, "rw", 0.02), ("Spring k", R32, "rw", 1.0), ("Damper c", R32, "rw", 0.0),
    ("Look-ahead", R32, "rw", 0.02), ("Guide k", R32, "rw", 1.0), ("Guide c", R32, "rw", 0.0),
    ("Guide lead", R32, "rw", 20.0), ("Soft-zone width", R32, "rw", 12.0),
    ("Soft-zone method", U8, "rw", 0, 0, 1), ("Recovery speed", R32, "rw", 20.0)])
rec(0x2200, "Clinician limits", [
    ("Max speed", R32, "rw", 160.0), ("Max force", R32, "rw", 80.0),
    ("Workspace min x", R32, "rw", 2.0), ("Workspace min y", R32, "rw", 2.0),
    ("Workspace max x", R32, "rw", 648.0), ("Workspace max y", R32, "rw", 548.0)])
rec(0x2201, "Device limits", [
    ("Max speed", R32, "ro", 160.0), ("Max force", R32, "ro", 80.0),
    ("Soft min x", R32, "ro", 2.0), ("Soft min y", R32, "ro", 2.0),
    ("Soft max x", R32, "ro", 648.0), ("Soft max y", R32, "ro", 548.0)])
rec(0x2300, "Active map", [
    ("Width", U16, "ro", 0), ("Height", U16, "ro", 0), ("Resolution", R32, "ro", 0.0),
    ("Origin x", R32, "ro", 0.0), ("Origin y", R32, "ro", 0.0), ("CRC32", U32, "ro", 0),
    ("Generation", U32, "ro", 0), ("Tiles used", U16, "ro", 0), ("Tile capacity", U16, "ro", 0)])
rec(0x2310, "Map upload", [
    ("Width", U16, "rw", 0, 1, 65504), ("Height", U16, "rw", 0, 1, 65504), ("Resolution", R32, "rw", 0.25),
    ("Origin x", R32, "rw", 0.0), ("Origin y", R32, "rw", 0.0), ("CRC32", U32, "rw", 0),
    ("Commit", U8, "wo", 0, 1, 1), ("Bytes received", U32, "ro", 0), ("Capacity", U32, "ro", 0),
    ("Commit status", U32, "ro", 0)])
var(0x2311, "Map data", DOMAIN, "rw")
rec(0x2320, "Map edit", [
    ("Shape", U8, "rw", 1, 1, 3), ("Value", U8, "rw", 1, 0, 1), ("P0", R32, "rw", 0.0), ("P1", R32, "rw", 0.0),
    ("P2", R32, "rw", 0.0), ("P3", R32, "rw", 0.0), ("Execute", U8, "wo", 0, 1, 1),
    ("Status", U32, "ro", 0)])
var(0x2321, "Polyline points", DOMAIN, "rw")
rec(0x2400, "Virtual leading point", [("x", R32, "rw", 0.0), ("y", R32, "rw", 0.0)])
rec(0x2401, "Game target", [("x", R32, "rw", 0.0), ("y", R32, "rw", 0.0)])
rec(0x2402, "Host link counters", [("RPDOs rejected", U32, "ro", 0)])
rec(0x2500, "Position", [("x", R32, "ro", 0.0), ("y", R32, "ro", 0.0)])
rec(0x2501, "Velocity", [("x", R32, "ro", 0.0), ("y", R32, "ro", 0.0)])
rec(0x2502, "Force", [("x", R32, "ro", 0.0), ("y", R32, "ro", 0.0), ("z", R32, "ro", 0.0)])
var(0x2503, "Status flags", U8, "ro", 0)
rec(0x2504, "Target velocity", [("x", R32, "ro", 0.0), ("y", R32, "ro", 0.0)])

PDO_MAPPABLE = {(0x2500, 1), (0x2500, 2), (0x2501, 1), (0x2501, 2), (0x2502, 1), (0x2502, 2),
                (0x2504, 1), (0x2504, 2),
                (0x2000, 1), (0x2000, 2), (0x2000, 3), (0x2000, 4), (0x2503, None),
                (0x2400, 1), (0x2400, 2), (0x2401, 1), (0x2401, 2)}


def fmt(t, v):
    if v is None:
        return None
    if t == R32:
        return repr(float(v))
    if t == VSTR:
        return v
    return f"0x{int(v):X}" if int(v) > 9 else str(int(v))


def entry(lines, t, acc, default, low, high, mappable):
    lines.append(f"DataType=0x{t:04X}")
    lines.append(f"AccessType={'rw' if acc == 'rwc' else acc}")
    if default is not None:
        lines.append(f"DefaultValue={fmt(t, default)}")
    if low is not None:
        lines.append(f"LowLimit={fmt(t, low)}")
    if high is not None:
        lines.append(f"HighLimit={fmt(t, high)}")
    lines.append(f"PDOMapping={1 if mappable else 0}")


def eds():
    objs = {}
    for e in E:
        objs.setdefault(e[0], []).append(e)
    mand = [i for i in (0x1000, 0x1001, 0x1018) if i in objs]
    opt = [i for i in sorted(objs) if i < 0x2000 and i not in mand]
    man = [i for i in sorted(objs) if i >= 0x2000]
    L = ["[FileInfo]", "FileName=gard.eds", "FileVersion=1", "FileRevision=0", "EDSVersion=4.0",
         "Description=GARD controller (firmware) as a CANopen device, node 0x10; docs/device-od.md",
         "CreatedBy=firmware/tests/gen_od.py", "", "[DeviceInfo]", "VendorName=GARD project",
         "VendorNumber=0x00000000", "ProductName=GARD controller", "ProductNumber=0x47415244",
         "RevisionNumber=0x00010000", "OrderCode=", "BaudRate_10=0", "BaudRate_20=0", "BaudRate_50=0",
         "BaudRate_125=0", "BaudRate_250=0", "BaudRate_500=0", "BaudRate_800=0", "BaudRate_1000=1",
         "SimpleBootUpMaster=0", "SimpleBootUpSlave=1", "Granularity=0", "DynamicChannelsSupported=0",
         "GroupMessaging=0", "NrOfRXPDO=2", "NrOfTXPDO=4", "LSS_Supported=0", "", "[DummyUsage]"]
    for d in range(1, 8):
        L.append(f"Dummy{d:04X}=0")
    L.append("")
    for title, lst in (("MandatoryObjects", mand), ("OptionalObjects", opt), ("ManufacturerObjects", man)):
        L.append(f"[{title}]")
        L.append(f"SupportedObjects={len(lst)}")
        for n, i in enumerate(lst, start=1):
            L.append(f"{n}=0x{i:04X}")
        L.append("")
    for i in sorted(objs):
        es = objs[i]
        if es[0][1] == "REC":
            _, _, name, array, n, *_ = es[0]
            L += [f"[{i:04X}]", f"ParameterName={name}", f"ObjectType=0x{8 if array else 9}",
                  f"SubNumber={len([e for e in es[1:]]) + (0 if any(e[1] == 0 for e in es[1:]) else 1)}", ""]
            if not any(e[1] == 0 for e in es[1:]):
                top = max(e[1] for e in es[1:])
                L += [f"[{i:04X}sub0]", "ParameterName=Highest sub-index supported", "ObjectType=0x7",
                      "DataType=0x0005", "AccessType=ro", f"DefaultValue={top}", "PDOMapping=0", ""]
            for e in es[1:]:
                L += [f"[{i:04X}sub{e[1]:X}]", f"ParameterName={e[2]}", "ObjectType=0x7"]
                entry(L, e[3], e[4], e[5], e[6], e[7], (i, e[1]) in PDO_MAPPABLE)
                L.append("")
        else:
            e = es[0]
            L += [f"[{i:04X}]", f"ParameterName={e[2]}", "ObjectType=0x7"]
            entry(L, e[3], e[4], e[5], e[6], e[7], (i, None) in PDO_MAPPABLE)
            L.append("")
    return "\n".join(L)


def ctable():
    acc_c = {"ro": "GARD_OD_RO", "rw": "GARD_OD_RW", "wo": "GARD_OD_WO", "rwc": "GARD_OD_RW"}
    t_c = {U8: "GARD_OD_U8", U16: "GARD_OD_U16", U32: "GARD_OD_U32", I32: "GARD_OD_I32",
           R32: "GARD_OD_R32", VSTR: "GARD_OD_VSTR", DOMAIN: "GARD_OD_DOMAIN"}
    rows = []
    for e in E:
        if e[1] == "REC":
            has0 = any(x[0] == e[0] and x[1] == 0 for x in E if x[1] != "REC")
            if not has0:
                rows.append(f"    {{0x{e[0]:04X}u, 0u, GARD_OD_U8, GARD_OD_RO}}, /* highest sub-index */")
            continue
        sub = 0 if e[1] is None else e[1]
        rows.append(f"    {{0x{e[0]:04X}u, {sub}u, {t_c[e[3]]}, {acc_c[e[4]]}}}, /* {e[2]} */")
    head = ("/* Generated by firmware/tests/gen_od.py from the table that also makes\n"
            " * firmware/gard.eds (docs/device-od.md). Do not edit by hand. */\n"
            "#ifndef GARD_DEVICE_OD_TABLE_H\n#define GARD_DEVICE_OD_TABLE_H\n\n"
            "static const gard_od_entry_t gard_od_table[] = {\n")
    return head + "\n".join(rows) + "\n};\n\n#endif /* GARD_DEVICE_OD_TABLE_H */\n"


if __name__ == "__main__":
    (ROOT / "firmware" / "gard.eds").write_text(eds() + "\n")
    (ROOT / "firmware" / "src" / "device_od_table.h").write_text(ctable())
    print(f"{len(E)} entries")
