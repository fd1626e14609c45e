"""Exit 1, naming each, when a pytest JUnit report records a skipped test (an xfail counts too: pytest writes it
as skipped), or records no test at all; CI must run everything. Usage: python3 .ci/skips.py junit.xml"""
import sys
import xml.etree.ElementTree as ET


def main(path: str) -> int:
    root = ET.parse(path).getroot()
    cases = list(root.iter("testcase"))
    skipped = [(f"{c.get('classname', '')}::{c.get('name', '')}".strip(":"), s.get("message", ""))
               for c in cases for s in c.findall("skipped")]
    if not cases:
        print(f".ci/skips.py: {path} records no test", file=sys.stderr)
        return 1
    for name, why in skipped:
        print(f".ci/skips.py: skipped: {name}: {why}", file=sys.stderr)
    if skipped:
        print(f".ci/skips.py: {len(skipped)} of {len(cases)} tests skipped: CI must run every test", file=sys.stderr)
        return 1
    print(f".ci/skips.py: {len(cases)} tests, none skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
