"""btsmc_ros: learning observer and barrier sliding mode control for unicycle robots."""

__version__ = '0.1.0'
