import sys
import os
sys.path.append(os.path.abspath("C:/RoboDK/Posts/"))
from RASM_Dofbot5 import *

import math
def Pose(xyzrpw):
    [x,y,z,r,p,w] = xyzrpw
    a = r*math.pi/180
    b = p*math.pi/180
    c = w*math.pi/180
    ca = math.cos(a)
    sa = math.sin(a)
    cb = math.cos(b)
    sb = math.sin(b)
    cc = math.cos(c)
    sc = math.sin(c)
    return Mat([[cb*ca, ca*sc*sb - cc*sa, sc*sa + cc*ca*sb, x],[cb*sa, cc*ca + sc*sb*sa, cc*sb*sa - ca*sc, y],[-sb, cb*sc, cc*cb, z],[0,0,0,1]])

robot = RobotPost(r'RASM_Dofbot5', r'Dofbot 5-axis', 5, axes_type=['R','R','R','R','R'])

robot.setFrame(Pose([120,0,0,0,0,0]),1,r'Table 1')
robot.setTool(Pose([20,0,0,0,0,0]),1,r'Gripper 1')
robot.MoveJ(None,[0,0,0,-90,0],None)
robot.setSpeed(40)
robot.MoveJ(Pose([10,-60,50,0,90,24.775]),[-24.775141,48.428886,53.041059,-11.469946,0],[0.0,0.0,0.0])
robot.MoveL(Pose([10,-60,20,0,90,24.775]),[-24.775141,56.554082,60.096903,-26.650985,0],[0.0,0.0,0.0])
robot.setDO(0,1)
robot.MoveL(Pose([10,-60,50,0,90,24.775]),[-24.775141,48.428886,53.041059,-11.469946,0],[0.0,0.0,0.0])
robot.MoveJ(Pose([0,70,50,0,90,-30.256]),[30.256437,44.970093,59.080616,-14.050709,0],[0.0,0.0,0.0])
robot.MoveL(Pose([0,70,22,0,90,-30.256]),[30.256437,52.902532,65.550467,-28.452999,0],[0.0,0.0,0.0])
robot.setDO(0,0)
robot.MoveL(Pose([0,70,50,0,90,-30.256]),[30.256437,44.970093,59.080616,-14.050709,0],[0.0,0.0,0.0])
robot.MoveJ(None,[0,0,0,-90,0],None)
robot.ProgFinish(r'PickPlace2017')
robot.ProgSave(r'C:/Users/User1/Desktop/',r'PickPlace2017',False,'C:/Program Files/Notepad++/notepad++.exe')
