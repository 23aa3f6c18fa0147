"""pytest plugin of sitl_sim (fixtures sitl_fleet and sitl_vehicle arrive with issue 7)."""
