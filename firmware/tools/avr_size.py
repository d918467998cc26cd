"""Print the flash and RAM use of an AVR image and fail when it does not fit the board.

    python3 tools/avr_size.py build/avr/uno/zrob.elf uno 32256 2048 512

flash = .text + .data (initialised data is stored in flash), static RAM = .data + .bss
(+ .noinit); `reserve` bytes of RAM must stay free for the stack.
"""

import subprocess
import sys


def sections(elf: str) -> dict[str, int]:
    out = subprocess.run(["avr-size", "-A", elf], check=True, capture_output=True, text=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def main(argv: list[str]) -> int:
    elf, board, flash_max, ram_max, reserve = argv[0], argv[1], int(argv[2]), int(argv[3]), int(argv[4])
    s = sections(elf)
    flash = s.get(".text", 0) + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
    print(f"{board}: flash {flash} of {flash_max} bytes ({100 * flash / flash_max:.1f} %), "
          f"static RAM {ram} of {ram_max} bytes ({100 * ram / ram_max:.1f} %), "
          f"{ram_max - ram} left for the stack (needs {reserve})")
    if flash > flash_max:
        print(f"{board}: the image does not fit the flash", file=sys.stderr)
        return 1
    if ram + reserve > ram_max:
        print(f"{board}: static RAM leaves less than {reserve} bytes for the stack", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
