from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'grasp_friction_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'examples'), glob('examples/*.yaml')),
    ],
    install_requires=['setuptools', 'numpy'],
    extras_require={
        'test': [
            'pytest',
            'hypothesis',
            'cvxpy',
            'clarabel',
            'rosbags',
            'matplotlib',
            'pyyaml',
            # ament_flake8 runs flake8 with these plugins but does not depend on them.
            'flake8',
            'flake8-builtins',
            'flake8-comprehensions',
            'flake8-docstrings',
            'flake8-import-order',
            'flake8-quotes',
            # ament_pep257 needs pydocstyle and does not depend on it either.
            'pydocstyle',
        ],
        'tools': ['rosbags', 'matplotlib', 'pyyaml'],
    },
    zip_safe=True,
    maintainer='grasp_friction_node maintainers',
    maintainer_email='maintainers@users.noreply.graspfrictionnode.example',
    description='Per-finger friction wrenches and minimum grip forces for three-finger grasps.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'grasp_friction_node = grasp_friction_node.node:main',
            'grasp-friction = grasp_friction_node.cli:main',
        ],
    },
)
