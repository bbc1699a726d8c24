"""The geofence a vehicle keeps from its fence list: inclusion and exclusion polygons and
circles, in the world's north-east plane.

Built once per upload (`Fence.of`, each vertex and centre through the world's geodesy), tested
every step. The rule is PX4's (navigator geofence.cpp): a position is inside when it is in at
least one inclusion area (if there are any) and in no exclusion area. Altitudes are not checked
(PX4's GF_MAX_VER_DIST is off by default); a vertex polygon is a run of param1 vertices of one
command, as MAVLink's fence items are.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission_items import Item

NE = tuple[float, float]
NedOf = Callable[[float, float, float], tuple[float, float, float]]
INCLUSIVE = frozenset({mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                       mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION})
POLYGONS = frozenset({mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                      mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
CIRCLES = frozenset({mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                     mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})


@dataclass(frozen=True)
class Polygon:
    inclusion: bool
    vertices: tuple[NE, ...]

    def contains(self, p: NE) -> bool:
        """Even-odd ray casting in the north-east plane."""
        inside = False
        v = self.vertices
        j = len(v) - 1
        for i in range(len(v)):
            (ni, ei), (nj, ej) = v[i], v[j]
            if (ei > p[1]) != (ej > p[1]):
                n_cross = ni + (p[1] - ei) * (nj - ni) / (ej - ei)
                if p[0] < n_cross:
                    inside = not inside
            j = i
        return inside


@dataclass(frozen=True)
class Circle:
    inclusion: bool
    centre: NE
    radius_m: float

    def contains(self, p: NE) -> bool:
        dn, de = p[0] - self.centre[0], p[1] - self.centre[1]
        return dn * dn + de * de <= self.radius_m * self.radius_m


@dataclass(frozen=True)
class Fence:
    """The areas of one vehicle's fence list (empty: no fence)."""

    polygons: tuple[Polygon, ...] = ()
    circles: tuple[Circle, ...] = ()
    skipped: list[int] = field(default_factory=list, compare=False)  # items not understood

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def allows(self, p: NE) -> bool:
        """PX4's rule: in an inclusion area (when there is one), in no exclusion area."""
        areas: list[Polygon | Circle] = [*self.polygons, *self.circles]
        inclusions = [a for a in areas if a.inclusion]
        if inclusions and not any(a.contains(p) for a in inclusions):
            return False
        return not any(a.contains(p) for a in areas if not a.inclusion)

    @classmethod
    def of(cls, items: list[Item], ned_of: NedOf) -> Fence:
        """The fence of an uploaded fence list (vertices grouped by their param1 count)."""
        polygons: list[Polygon] = []
        circles: list[Circle] = []
        skipped: list[int] = []
        k = 0
        while k < len(items):
            item = items[k]
            if item.command in CIRCLES:
                n, e, _ = ned_of(item.x, item.y, 0.0)
                circles.append(Circle(item.command in INCLUSIVE, (n, e), item.params[0]))
                k += 1
            elif item.command in POLYGONS:
                count = round(item.params[0])
                run = items[k:k + count]
                if count < 3 or len(run) < count or any(i.command != item.command for i in run):
                    skipped.append(k)
                    k += 1
                    continue
                vertices = tuple(ned_of(i.x, i.y, 0.0)[:2] for i in run)
                polygons.append(Polygon(item.command in INCLUSIVE, vertices))
                k += count
            else:  # the return point: not used here
                k += 1
        return cls(tuple(polygons), tuple(circles), skipped)
