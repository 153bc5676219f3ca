UPDATE ego_pose SET x = x * 1e300 WHERE rowid % 7 = 0;
