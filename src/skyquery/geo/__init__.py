"""Geometry: the region frame, the grid, the camera model and raster/vector layers."""

from skyquery.geo.camera import Camera as Camera
from skyquery.geo.camera import Intrinsics as Intrinsics
from skyquery.geo.camera import Pose as Pose
from skyquery.geo.crs import Region as Region
from skyquery.geo.crs import wrap_angle_rad as wrap_angle_rad
from skyquery.geo.crs import yaw_deg_cw_north_to_rad_ccw_east as yaw_deg_cw_north_to_rad_ccw_east
from skyquery.geo.crs import yaw_rad_ccw_east_to_deg_cw_north as yaw_rad_ccw_east_to_deg_cw_north
from skyquery.geo.grid import Grid as Grid
from skyquery.geo.raster import RasterizeParams as RasterizeParams
from skyquery.geo.raster import ResampleParams as ResampleParams
from skyquery.geo.raster import geojson_fraction as geojson_fraction
from skyquery.geo.raster import geojson_mask as geojson_mask
from skyquery.geo.raster import grid_transform as grid_transform
from skyquery.geo.raster import rasterize_fraction as rasterize_fraction
from skyquery.geo.raster import rasterize_mask as rasterize_mask
from skyquery.geo.raster import read_geotiff as read_geotiff
from skyquery.geo.raster import read_png as read_png
from skyquery.geo.raster import read_world_file as read_world_file
from skyquery.geo.raster import threshold_mask as threshold_mask
from skyquery.geo.vector import geometries_to_local as geometries_to_local
from skyquery.geo.vector import load_geojson_local as load_geojson_local
from skyquery.geo.vector import read_geojson as read_geojson
