UPDATE lidar_pc SET timestamp = -timestamp;
