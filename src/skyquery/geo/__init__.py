"""Geometry: the region frame, the grid, the camera model and raster layers."""

from skyquery.geo.camera import Camera as Camera
from skyquery.geo.camera import Intrinsics as Intrinsics
from skyquery.geo.camera import Pose as Pose
from skyquery.geo.crs import Region as Region
from skyquery.geo.crs import wrap_angle_rad as wrap_angle_rad
from skyquery.geo.crs import yaw_deg_cw_north_to_rad_ccw_east as yaw_deg_cw_north_to_rad_ccw_east
from skyquery.geo.crs import yaw_rad_ccw_east_to_deg_cw_north as yaw_rad_ccw_east_to_deg_cw_north
