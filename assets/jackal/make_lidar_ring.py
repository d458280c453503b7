"""Regenerate the LiDAR ring (sites + rangefinders) between the markers in jackal.xml.

    python assets/jackal/make_lidar_ring.py [BEAMS]

The ring is data, not design: one site per beam at the LiDAR's height on the root body,
its +z axis pointing horizontally at the beam angle (a MuJoCo rangefinder measures along
its site's +z).
"""

import math
import pathlib
import sys

BEAMS = int(sys.argv[1]) if len(sys.argv) > 1 else 360
path = pathlib.Path(__file__).with_name("jackal.xml")
text = path.read_text()

sites = []
sensors = []
for i in range(BEAMS):
    a = 2 * math.pi * i / BEAMS
    axis = f"{math.cos(a):.6f} {math.sin(a):.6f} 0"
    sites.append(f'      <site name="beam{i:03d}" class="beam" zaxis="{axis}"/>')
    sensors.append(f'    <rangefinder name="range{i:03d}" site="beam{i:03d}" cutoff="30"/>')


def splice(text: str, tag: str, lines: list[str]) -> str:
    start = f"<!-- {tag} begin -->"
    end = f"<!-- {tag} end -->"
    a = text.index(start) + len(start)
    b = text.index(end)
    indent = text[text.rfind("\n", 0, b) + 1 : b]
    return text[:a] + "\n" + "\n".join(lines) + "\n" + indent + text[b:]


text = splice(text, "lidar sites", sites)
text = splice(text, "lidar sensors", sensors)
path.write_text(text)
print(f"wrote {BEAMS} beams to {path}")
