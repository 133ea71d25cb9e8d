
vol-0123456789abcdefvol-fedcba9876543210