UPDATE lidar_pc SET timestamp = 0;
