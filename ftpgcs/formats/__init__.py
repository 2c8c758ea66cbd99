"""File formats ftpgcs writes and reads: plan.json now; mission files in the missions layer."""
