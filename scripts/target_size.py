#!/usr/bin/env python3
"""Size and stack report of the STM32F405 firmware ELF (Python 3, stdlib only).

    scripts/target_size.py [--elf build/stm32f405/firmware/gard_stm32f405.elf]

Prints JSON: flash_bytes, ram_bytes (SRAM), ccm_bytes, tick_stack_bytes and the
budget checks (firmware + core <= 128 KB flash, <= 128 KB RAM); exits 1 when a
budget is exceeded, 2 when the report cannot be made.

Memory: from `arm-none-eabi-size -A` (section sizes and addresses) and
`arm-none-eabi-objdump -h` (which sections are loaded from flash). Flash is
every section loaded from flash, including the .data image; RAM is every
allocated section in SRAM (.data, .bss); CCM is the reserved stack. The RAM
budget is checked on SRAM + CCM together ("the whole stack in <= 128 KB"),
which is stricter than the 128 KB of SRAM alone.

Stack (method): GCC's -fstack-usage gives each function's own frame (.su
files of the ELF's objects: the port, gard_fw, gard_core). The call graph comes
from `arm-none-eabi-objdump -d`: bl/blx <f> are calls, b/b.w/b<cc> <g> to
another function's entry are tail calls and counted as calls (an upper
bound: a tail call reuses the caller's frame). Indirect calls (blx rN, and
bx rN other than a return) may reach any function whose address is taken
(a 32-bit word equal to its address | 1 anywhere in .text - literal pools,
.rodata tables of handlers - or .data; the vector table is left out, its
handlers are roots), except one that leads back to the caller through
direct calls: that would be recursion through a callback, which the code
does not do, and keeping it would invent cycles (indirect_edges_cut).
Functions without a .su entry (newlib, libgcc) get every push/stmdb,
vpush and sub sp of their body summed. A root's worst case is its frame plus
the deepest callee, recursively; recursion is reported and makes the figure
unbounded. tick_stack_bytes is gard_fw_tick's tree. The whole stack: the
port's main loop polls with interrupts masked (PRIMASK), so an interrupt
only ever finds main's own frame below it; the worst case is the larger of
(a) the reset handler's tree (start-up, main, gard_fw_poll) plus a fault
handler, and (b) main's frame, then SysTick's tree (the tick), a CAN
interrupt's tree and a fault handler nested on it. Each exception frame is
108 bytes (26 words with the FPU's lazily stacked context, plus 4 for the
8-byte alignment).
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import re
import subprocess
import sys

FLASH = (0x08000000, 0x08100000)
SRAM = (0x20000000, 0x20020000)
CCM = (0x10000000, 0x10010000)
FLASH_BUDGET = 128 * 1024
RAM_BUDGET = 128 * 1024
EXC_FRAME_FP = 26 * 4 + 4
TICK_ROOT = "gard_fw_tick"

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_ELF = os.path.join(ROOT, "build", "stm32f405", "firmware", "gard_stm32f405.elf")


class ReportError(Exception):
    pass


def run(tool: str, *args: str) -> str:
    try:
        return subprocess.run([tool, *args], check=True, capture_output=True, text=True).stdout
    except FileNotFoundError as e:
        raise ReportError(f"{tool} not found (install the arm-none-eabi binutils)") from e
    except subprocess.CalledProcessError as e:
        raise ReportError(f"{tool} {' '.join(args)} failed: {e.stderr.strip()}") from e


def within(addr: int, region: tuple[int, int]) -> bool:
    return region[0] <= addr < region[1]


# --- memory -------------------------------------------------------------------

def sections(elf: str, size_tool: str, objdump: str) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for line in run(size_tool, "-A", elf).splitlines():
        m = re.match(r"^(\S+)\s+(\d+)\s+(\d+)\s*$", line)
        if m and m.group(1) != "Total":
            out[m.group(1)] = {"size": int(m.group(2)), "addr": int(m.group(3))}
    # objdump -h: "Idx Name Size VMA LMA File-off Algn" then a flags line
    lines = run(objdump, "-h", elf).splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^\s*\d+\s+(\S+)\s+([0-9a-f]+)\s+([0-9a-f]+)\s+([0-9a-f]+)\s", line)
        if m and m.group(1) in out and i + 1 < len(lines):
            flags = lines[i + 1]
            out[m.group(1)]["lma"] = int(m.group(4), 16)
            out[m.group(1)]["load"] = "LOAD" in flags
            out[m.group(1)]["alloc"] = "ALLOC" in flags
    return out


def memory(secs: dict[str, dict]) -> dict[str, int]:
    flash = ram = ccm = 0
    for s in secs.values():
        if not s.get("alloc") or s["size"] == 0:
            continue
        if s.get("load") and within(s.get("lma", s["addr"]), FLASH):
            flash += s["size"]
        if within(s["addr"], SRAM):
            ram += s["size"]
        elif within(s["addr"], CCM):
            ccm += s["size"]
    return {"flash_bytes": flash, "ram_bytes": ram, "ccm_bytes": ccm}


# --- stack ------------------------------------------------------------------------

def base_name(name: str) -> str:
    """march.constprop.0 -> march.constprop (the .su spelling)."""
    return re.sub(r"\.\d+$", "", name)


def read_su(dirs: list[str]) -> tuple[dict[str, int], list[str]]:
    frames: dict[str, int] = {}
    dynamic: list[str] = []
    files = [f for d in dirs for f in glob.glob(os.path.join(d, "**", "*.su"), recursive=True)]
    if not files:
        raise ReportError(f"no .su files under {dirs} (build with -fstack-usage)")
    for path in files:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                parts = line.rstrip("\n").split("\t")
                if len(parts) < 3:
                    continue
                name = parts[0].rsplit(":", 1)[-1]
                size = int(parts[1])
                if "dynamic" in parts[2] and "bounded" not in parts[2]:
                    dynamic.append(name)
                frames[name] = max(size, frames.get(name, 0))  # static twins: the larger
    return frames, dynamic


FUNC_RE = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
INSN_RE = re.compile(r"^\s+([0-9a-f]+):\s+(?:[0-9a-f]{4}(?: [0-9a-f]{4})?\s+)?(\S+)\s*(.*)$")
TARGET_RE = re.compile(r"<([^>+]+)(\+0x[0-9a-f]+)?>")


def reg_count(regs: str) -> int:
    n = 0
    for part in regs.strip("{} ").split(","):
        part = part.strip()
        m = re.match(r"^[rsd](\d+)-[rsd](\d+)$", part)
        n += int(m.group(2)) - int(m.group(1)) + 1 if m else (1 if part else 0)
    return n


def pushed_bytes(insns: list[tuple[str, str]]) -> int:
    """Upper bound of the frame of a function without a .su entry (newlib,
    libgcc, assembler): every push/stmdb sp!, vpush/vstmdb sp! and sub sp of
    its body, summed (pushes on different paths are counted together)."""
    total = 0
    for mnem, ops in insns:
        if mnem in ("push", "push.w") or (mnem.startswith("stmdb") and ops.startswith("sp!")):
            total += 4 * reg_count(ops[ops.index("{"):] if "{" in ops else ops)
        elif mnem == "vpush" or (mnem.startswith("vstmdb") and ops.startswith("sp!")):
            regs = ops[ops.index("{"):]
            total += (8 if "d" in regs else 4) * reg_count(regs)
        elif mnem in ("sub", "sub.w", "subw") and ops.startswith("sp, "):
            m = re.search(r"#(\d+)", ops)
            total += int(m.group(1)) if m else 0
    return total


def data_symbols(elf: str, objdump: str) -> set[str]:
    """Names of data objects (symbol flag O): constants placed in .text have a
    label in the disassembly but are not functions."""
    names = set()
    for line in run(objdump, "-t", elf).splitlines():
        m = re.match(r"^[0-9a-f]{8} .{6}O \S+\s+[0-9a-f]+ (?:\.hidden )?(\S+)$", line)
        if m:
            names.add(m.group(1))
    return names


def disassemble(elf: str, objdump: str, data: set[str]):
    """Functions (name -> addr), their instructions and literal words."""
    funcs: dict[str, int] = {}
    insns: dict[str, list[tuple[str, str]]] = {}
    words: set[int] = set()
    cur = None
    section = ""
    for line in run(objdump, "-d", "--no-show-raw-insn", elf).splitlines():
        if line.startswith("Disassembly of section "):
            section = line.split()[-1].rstrip(":")
            continue
        m = FUNC_RE.match(line)
        if m:
            cur = m.group(2)
            if cur in data:
                cur = None  # a constant placed in .text: its words still count below
                continue
            funcs[cur] = int(m.group(1), 16)
            insns[cur] = []
            continue
        m = INSN_RE.match(line)
        if not m:
            continue
        mnem, ops = m.group(2), m.group(3).split(";")[0].split("@")[0].strip()
        if mnem == ".word":
            if section != ".isr_vector":
                try:
                    words.add(int(ops.split()[0], 16))
                except (ValueError, IndexError):
                    pass
            continue
        if cur is not None:
            insns[cur].append((mnem, ops))
    return funcs, insns, words


def data_words(elf: str, objdump: str, names: list[str]) -> set[int]:
    words: set[int] = set()
    for name in names:
        try:
            dump = run(objdump, "-s", "-j", name, elf)
        except ReportError:
            continue
        for line in dump.splitlines():
            m = re.match(r"^\s+[0-9a-f]+\s+((?:[0-9a-f]{1,8}\s){1,4})", line)
            if not m:
                continue
            for w in m.group(1).split():
                if len(w) == 8:
                    words.add(int.from_bytes(bytes.fromhex(w), "little"))
    return words


BRANCH_RE = re.compile(r"^(bl|blx|b)(eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le)?(\.[nw])?$")


def reachable(start: str, edges: dict[str, set[str]]) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo.extend(edges.get(f, ()))
    return seen


def call_graph(funcs, insns, words):
    by_addr = {a: n for n, a in funcs.items()}
    taken = sorted({by_addr[w - 1] for w in words if w & 1 and (w - 1) in by_addr})
    direct: dict[str, set[str]] = {}
    indirect: list[str] = []
    for name, body in insns.items():
        out: set[str] = set()
        via_pointer = False
        for mnem, ops in body:
            t = TARGET_RE.search(ops)
            if BRANCH_RE.match(mnem) and t:
                callee = t.group(1)
                # a call, or a branch to another function's entry (tail call)
                if callee != name and callee in funcs and (mnem.startswith("bl") or not t.group(2)):
                    out.add(callee)
            elif mnem == "blx" or (mnem == "bx" and ops != "lr"):
                via_pointer = True
        if via_pointer:
            indirect.append(name)
        direct[name] = out
    # An indirect call in f may reach any address-taken g, except a g that
    # calls back into f by direct calls (that would be recursion through a
    # callback, which the code does not do): this removes the cycles that
    # "any pointer reaches any address-taken function" would invent.
    reach = {g: reachable(g, direct) for g in taken}
    edges = {f: set(c) for f, c in direct.items()}
    cut = 0
    for f in indirect:
        for g in taken:
            if g != f and f not in reach[g]:
                edges[f].add(g)
            else:
                cut += 1
    return edges, taken, sorted(indirect), cut


def worst(root: str, frames: dict[str, int], edges, recursion: list[list[str]]):
    memo: dict[str, tuple[int, list[str]]] = {}

    def go(f: str, path: list[str]) -> tuple[int, list[str]]:
        if f in memo:
            return memo[f]
        if f in path:
            recursion.append(path[path.index(f):] + [f])
            return 0, []
        best, best_path = 0, []
        for c in sorted(edges.get(f, ())):
            d, p = go(c, path + [f])
            if d > best:
                best, best_path = d, p
        memo[f] = (frames.get(f, 0) + best, [f] + best_path)
        return memo[f]

    return go(root, [])


STACK_GUARD_BYTES = 1024


def stack_report(elf: str, objdump: str, su_dirs: list[str], reserved: int) -> dict:
    su, dynamic = read_su(su_dirs)
    funcs, insns, words = disassemble(elf, objdump, data_symbols(elf, objdump))
    # every aligned word of .text (literal pools, const tables of function
    # pointers: .rodata is linked into .text) and .data
    words |= data_words(elf, objdump, [".text", ".data"])
    edges, taken, indirect, cut = call_graph(funcs, insns, words)
    frames: dict[str, int] = {}
    from_prologue: list[str] = []
    for name in funcs:
        key = base_name(name)
        if name in su or key in su:
            frames[name] = su.get(name, su.get(key, 0))
        else:
            frames[name] = pushed_bytes(insns[name])
            from_prologue.append(name)
    if TICK_ROOT not in funcs:
        raise ReportError(f"{TICK_ROOT} is not in {elf}")
    recursion: list[list[str]] = []

    def tree(root: str) -> dict:
        if root not in funcs:
            return {"bytes": 0, "path": []}
        b, p = worst(root, frames, edges, recursion)
        return {"bytes": b, "path": [f"{f} ({frames.get(f, 0)})" for f in p]}

    def code_length(root: str) -> int:
        """Instructions of a handler and everything it calls, each once: the
        length of one pass with no loop taken twice (QEMU cannot run the
        bxCAN handlers, so this is their cost per frame, statically)."""
        return sum(len(insns[f]) for f in reachable(root, edges) if f in insns) if root in funcs else 0

    tick = tree(TICK_ROOT)
    levels = {"reset": tree("Reset_Handler"), "systick": tree("SysTick_Handler"),
              "can_tx": tree("CAN1_TX_IRQHandler"), "can_rx0": tree("CAN1_RX0_IRQHandler"),
              "fault": tree("HardFault_Handler")}
    can = max(levels["can_tx"]["bytes"], levels["can_rx0"]["bytes"])
    fault = EXC_FRAME_FP + levels["fault"]["bytes"]
    # The main loop polls with PRIMASK set, so the tick and the CAN
    # interrupts only ever find main's own frame below them (at its WFI).
    main_floor = frames.get("Reset_Handler", 0) + frames.get("main", 0)
    thread = levels["reset"]["bytes"] + fault
    interrupts = (main_floor + EXC_FRAME_FP + levels["systick"]["bytes"] + EXC_FRAME_FP + can +
                  fault)
    total = max(thread, interrupts)
    return {
        "tick_stack_bytes": tick["bytes"],
        "tick_path": tick["path"],
        "isr_code_instructions": {"can_tx": code_length("CAN1_TX_IRQHandler"),
                                  "can_rx0": code_length("CAN1_RX0_IRQHandler")},
        "trees": {k: v["bytes"] for k, v in levels.items()},
        "reset_path": levels["reset"]["path"],
        "exception_frame_bytes": EXC_FRAME_FP,
        "worst_case_thread_bytes": thread,
        "worst_case_interrupts_bytes": interrupts,
        "worst_case_bytes": total,
        "reserved_bytes": reserved,
        "indirect_callers": indirect,
        "indirect_targets": taken,
        "indirect_edges_cut": cut,
        "frames_from_disassembly": sorted(from_prologue),
        "dynamic_frames": sorted(set(dynamic)),
        "recursion": recursion,
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--elf", default=DEFAULT_ELF)
    ap.add_argument("--su-dir", action="append", default=None,
                    help="directory searched for .su files (repeatable); default: the ELF's "
                         "own object directory and those of gard_fw and gard_core")
    ap.add_argument("--size-tool", default="arm-none-eabi-size")
    ap.add_argument("--objdump", default="arm-none-eabi-objdump")
    ap.add_argument("--flash-budget", type=int, default=FLASH_BUDGET)
    ap.add_argument("--ram-budget", type=int, default=RAM_BUDGET)
    args = ap.parse_args(argv)
    try:
        if not os.path.isfile(args.elf):
            raise ReportError(f"{args.elf} not found: cmake --preset stm32f405 && "
                              f"cmake --build build/stm32f405")
        elf_dir = os.path.dirname(os.path.abspath(args.elf))
        stem = os.path.splitext(os.path.basename(args.elf))[0]
        build = os.path.dirname(elf_dir)
        su_dirs = args.su_dir or [os.path.join(elf_dir, "CMakeFiles", f"{stem}.dir"),
                                  os.path.join(elf_dir, "CMakeFiles", "gard_fw.dir"),
                                  os.path.join(build, "c_core", "CMakeFiles", "gard_core.dir")]
        secs = sections(args.elf, args.size_tool, args.objdump)
        mem = memory(secs)
        # the lowest 1 KB is the MPU's guard (GARD_PORT_STACK_GUARD_BYTES, startup.c)
        stack = stack_report(args.elf, args.objdump, su_dirs, mem["ccm_bytes"] - STACK_GUARD_BYTES)
    except ReportError as e:
        print(f"target_size.py: {e}", file=sys.stderr)
        return 2
    ram_total = mem["ram_bytes"] + mem["ccm_bytes"]
    checks = {
        "flash_ok": mem["flash_bytes"] <= args.flash_budget,
        "ram_ok": ram_total <= args.ram_budget,
        "stack_ok": stack["worst_case_bytes"] <= stack["reserved_bytes"] and not stack["recursion"]
                    and not stack["dynamic_frames"],
    }
    report = {
        "elf": os.path.relpath(args.elf, ROOT),
        "flash_bytes": mem["flash_bytes"],
        "ram_bytes": mem["ram_bytes"],
        "ccm_bytes": mem["ccm_bytes"],
        "ram_total_bytes": ram_total,
        "tick_stack_bytes": stack["tick_stack_bytes"],
        "budget": {"flash_bytes": args.flash_budget, "ram_bytes": args.ram_budget,
                   "ram_checked": "SRAM + CCM", **checks},
        "ok": all(checks.values()),
        "sections": {k: {"addr": hex(v["addr"]), "size": v["size"]}
                     for k, v in secs.items() if v.get("alloc") and v["size"]},
        "stack": stack,
    }
    print(json.dumps(report, indent=1))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
