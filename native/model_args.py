"""Print the robot description's numbers as test_fk's arguments (the C tests take no constants of their own)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from robot_description import load  # noqa: E402

m = load()
o = [j.origin_mm for j in m.joints]
values = [o[0][2], o[1][2], o[2][2], o[3][2], o[4][0], m.table_z_mm, *m.lower_deg, *m.upper_deg]
print(" ".join(repr(float(v)) for v in values))
