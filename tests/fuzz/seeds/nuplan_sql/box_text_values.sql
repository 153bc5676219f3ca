UPDATE lidar_box SET yaw = 'north', width = NULL;
