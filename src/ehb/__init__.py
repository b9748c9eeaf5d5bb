"""ehb: electro-hydraulic brake pressure control after Xiong et al. (2018)."""

__version__ = "0.1.0"
