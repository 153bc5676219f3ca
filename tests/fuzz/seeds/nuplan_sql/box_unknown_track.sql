UPDATE lidar_box SET track_token = X'DEADBEEF' WHERE rowid % 3 = 0;
