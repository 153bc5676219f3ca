UPDATE scenario_tag SET lidar_pc_token = X'01', type = '';
