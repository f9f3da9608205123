"""The world simulator: a procedural city, agents, a drone with noisy sensors, a renderer."""

from skyquery.sim.agents import Agents as Agents
from skyquery.sim.agents import AgentsParams as AgentsParams
from skyquery.sim.drone import DroneParams as DroneParams
from skyquery.sim.drone import Route as Route
from skyquery.sim.drone import Trajectory as Trajectory
from skyquery.sim.drone import simulate_telemetry as simulate_telemetry
from skyquery.sim.fleet import FixedRoutes as FixedRoutes
from skyquery.sim.fleet import FleetParams as FleetParams
from skyquery.sim.fleet import RandomVisits as RandomVisits
from skyquery.sim.fleet import RouteSource as RouteSource
from skyquery.sim.fleet import run_fleet as run_fleet
from skyquery.sim.objects import ObjectStates as ObjectStates
from skyquery.sim.ortho import OrthoParams as OrthoParams
from skyquery.sim.render import Renderer as Renderer
from skyquery.sim.render import RenderParams as RenderParams
from skyquery.sim.render import VideoWriter as VideoWriter
from skyquery.sim.render import paper_camera as paper_camera
from skyquery.sim.scenario import ScenarioParams as ScenarioParams
from skyquery.sim.scenario import run_flight as run_flight
from skyquery.sim.scenario import write_world_truth as write_world_truth
from skyquery.sim.world import World as World
from skyquery.sim.world import WorldParams as WorldParams
from skyquery.sim.worldfile import load_world as load_world
