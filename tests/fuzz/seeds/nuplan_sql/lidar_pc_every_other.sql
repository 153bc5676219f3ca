DELETE FROM lidar_pc WHERE rowid % 2 = 0;
