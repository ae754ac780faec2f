"""The software-in-the-loop vehicle: JSBSim flight dynamics, terrain, a rendered downward
camera and a MAVLink vehicle endpoint, composed by a small runner."""
