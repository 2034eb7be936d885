"""From results to what is published: leaderboards, the visual report, the dataset gallery, statistics, performance sections."""
