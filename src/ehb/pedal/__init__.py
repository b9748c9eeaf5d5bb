"""The pedal side: feel simulator, reference pressure, differentiator, brake assist."""
