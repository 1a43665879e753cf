"""Reading results back and drawing them: run logs and trajectories, figures, the figure helper process."""
